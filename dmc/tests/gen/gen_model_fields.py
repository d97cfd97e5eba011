"""Writes dmc/tests/models_match/fields.rs from MuJoCo's own X-macro list of mjModel fields.

Run by hand when the MuJoCo headers change (never by `cargo test`):

    python3 dmc/tests/gen/gen_model_fields.py /usr/include/mujoco/mjxmacro.h \
        > dmc/tests/models_match/fields.rs && cargo fmt -p dmc
"""
import re
import sys

TYPES = {"mjtNum": "F64", "int": "I32", "mjtByte": "U8", "float": "F32", "char": "Char"}


def columns(text):
    text = text.strip()
    m = re.fullmatch(r"MJ_M\((\w+)\)(\*(\d+))?", text)
    if m:
        expr = f"m.{m.group(1)} as usize"
        return f"{expr} * {m.group(3)}" if m.group(3) else expr
    if text.isdigit():
        return text
    return f"sys::{text} as usize"


def main(path):
    src = open(path).read()
    pointers = src[src.index("#define MJMODEL_POINTERS "):src.index("// pointer fields of mjData")]
    # One X(type, name, rows, columns) per line; columns may hold parentheses (MJ_M(nq)).
    rows = re.findall(r"X\(\s*(\w+),\s*(\w+),\s*(\w+),\s*(.*?)\s*\)\s*\\?\s*$", pointers, re.M)
    ints_block = src[src.index("#define MJMODEL_INTS"):src.index("#define MJMODEL_POINTERS_PREAMBLE")]
    ints = re.findall(r"X\( (\w+) \)", ints_block)
    out = sys.stdout
    out.write("//! Every array and size of MuJoCo 2.2.2's `mjModel`, transcribed by\n"
              "//! `tests/gen/gen_model_fields.py` from the `MJMODEL_POINTERS` and `MJMODEL_INTS`\n"
              "//! X-macros of `mjxmacro.h` (the header's own list of what a model holds), so no\n"
              "//! field is left out by hand.\n\n"
              "use mujoco::sys;\n\nuse super::compare::{Array, Values};\n\n")
    out.write("/// The size fields (`nq`, `nv`, ..., `nbuffer`).\n")
    out.write("pub fn sizes(m: &sys::mjModel) -> Vec<(&'static str, i64)> {\n    vec![\n")
    for name in ints:
        out.write(f'        ("{name}", i64::from(m.{name})),\n')
    out.write("    ]\n}\n\n")
    out.write("/// Every array, with its length from the model's sizes (rows x columns).\n")
    out.write("pub fn arrays(m: &sys::mjModel) -> Vec<Array> {\n")
    out.write("    // SAFETY (every read): in a compiled model, each pointer holds `rows x columns`\n"
              "    // values of its type, the sizes mjxmacro.h gives for it.\n")
    out.write("    unsafe {\n        vec![\n")
    for ty, name, nrows, cols in rows:
        out.write(f'            Array::read("{name}", Values::{TYPES[ty]}(m.{name}), m.{nrows}, {columns(cols)}),\n')
    out.write("        ]\n    }\n}\n")


if __name__ == "__main__":
    main(sys.argv[1])

//! Reading a network tensor into an initializer: float32 on the host, C order, finite.

use tch::{Device, Kind, Tensor};
use tract_onnx::pb;

use super::error::ExportError;
use runtime::onnx_proto::f32_tensor;

/// The tensor `t` as the initializer `name`, checked to have `dims` and only finite values
/// (a diverged run's NaN weights would otherwise export into a policy that fails every call).
pub fn initializer(name: &str, t: &Tensor, dims: &[i64]) -> Result<pb::TensorProto, ExportError> {
    let size = t.size();
    if size != dims {
        return Err(ExportError::WeightShape {
            name: name.to_string(),
            got: size,
            expected: dims.to_vec(),
        });
    }
    let values = tch::no_grad(|| {
        let host = t
            .f_to_device(Device::Cpu)?
            .f_to_kind(Kind::Float)?
            .f_contiguous()?
            .f_flatten(0, -1)?;
        Vec::<f32>::try_from(host)
    })
    .map_err(|source| ExportError::Weight {
        name: name.to_string(),
        source,
    })?;
    if let Some(index) = values.iter().position(|v| !v.is_finite()) {
        return Err(ExportError::NonFiniteWeight {
            name: name.to_string(),
            index,
            value: values[index],
        });
    }
    Ok(f32_tensor(name, dims, values))
}

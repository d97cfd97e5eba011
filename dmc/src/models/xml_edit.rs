//! Minimal, format-preserving edits of an MJCF template.
//!
//! dm_control builds some models by editing an XML tree with lxml and serialising it again.
//! Here a real XML parser (roxmltree) only *locates* elements and attributes by byte range, and
//! the edits are spliced into the original text, so a generated model keeps the template's
//! layout and comments and every untouched value stays byte-for-byte what the template says.

use std::ops::Range;

use roxmltree::{Document, Node};

use super::ModelError;

/// A parsed template: finds the elements to edit.
pub(crate) struct Template<'a> {
    file: &'a str,
    doc: Document<'a>,
}

/// The splices to apply to a template's text. Kept apart from [`Template`] so that nodes
/// borrowed from the document can be passed to the edits.
pub(crate) struct Splices<'a> {
    text: &'a str,
    /// (byte range to replace, replacement); a removal replaces with "".
    edits: Vec<(Range<usize>, String)>,
}

impl<'a> Template<'a> {
    /// Parses `text`; `file` names it in errors.
    pub fn parse(file: &'a str, text: &'a str) -> Result<Self, ModelError> {
        let doc = Document::parse(text).map_err(|source| ModelError::Parse {
            file: file.to_string(),
            source,
        })?;
        Ok(Template { file, doc })
    }

    /// The root `<mujoco>` element.
    pub fn root(&self) -> Node<'_, 'a> {
        self.doc.root_element()
    }

    /// The first `<tag name="name">` anywhere (lxml's `.//tag[@name='name']`).
    pub fn element(&self, tag: &str, name: &str) -> Result<Node<'_, 'a>, ModelError> {
        self.doc
            .descendants()
            .find(|n| n.has_tag_name(tag) && n.attribute("name") == Some(name))
            .ok_or_else(|| ModelError::MissingElement {
                file: self.file.to_string(),
                tag: tag.to_string(),
                name: name.to_string(),
            })
    }

    /// Every element with this tag anywhere (lxml's `.//tag`).
    pub fn elements(&self, tag: &'a str) -> impl Iterator<Item = Node<'_, 'a>> + '_ {
        self.doc.descendants().filter(move |n| n.has_tag_name(tag))
    }

    /// The text the template was parsed from, ready for splicing.
    pub fn splices(&self) -> Splices<'a> {
        Splices {
            text: self.doc.input_text(),
            edits: Vec::new(),
        }
    }
}

impl Splices<'_> {
    /// Removes an element with everything inside it, with the indentation before it on its
    /// line and the line break after it, so no blank line is left behind.
    pub fn remove(&mut self, node: Node<'_, '_>) {
        let range = node.range();
        let bytes = self.text.as_bytes();
        let mut start = range.start;
        while start > 0 && matches!(bytes[start - 1], b' ' | b'\t') {
            start -= 1;
        }
        let mut end = range.end;
        let at_line_start = start == 0 || bytes[start - 1] == b'\n';
        if at_line_start && bytes.get(end) == Some(&b'\n') {
            end += 1;
        } else {
            start = range.start;
        }
        self.edits.push((start..end, String::new()));
    }

    /// Sets `attr` of `node` to `value` (replacing it or adding it).
    pub fn set_attribute(&mut self, node: Node<'_, '_>, attr: &str, value: &str) {
        match node.attributes().find(|a| a.name() == attr) {
            Some(a) => self.edits.push((a.range_value(), value.to_string())),
            None => {
                // Right after `<tag`.
                let at = node.range().start + 1 + node.tag_name().name().len();
                self.edits.push((at..at, format!(" {attr}=\"{value}\"")));
            }
        }
    }

    /// Appends `children` (XML text) as the last content of `node`.
    pub fn append_children(&mut self, node: Node<'_, '_>, children: &str) {
        let range = node.range();
        let inner = &self.text[range.clone()];
        if inner.ends_with("/>") {
            // `<tag .../>` becomes `<tag ...>children</tag>`.
            let at = range.end - 2;
            let close = format!(">{children}</{}>", node.tag_name().name());
            self.edits.push((at..range.end, close));
        } else {
            // Before the closing tag `</tag>`.
            let at = range.start + inner.rfind("</").unwrap_or(inner.len());
            self.edits.push((at..at, children.to_string()));
        }
    }

    /// The edited text. Edits inside a removed element are dropped with it.
    pub fn finish(mut self) -> String {
        // Stable sort: inserts at the same position keep the order they were made in.
        self.edits
            .sort_by_key(|(r, _)| (r.start, std::cmp::Reverse(r.end)));
        let mut out = String::with_capacity(self.text.len());
        let mut pos = 0;
        for (range, replacement) in self.edits {
            if range.start < pos {
                // Inside something already replaced (e.g. a site in a removed body).
                continue;
            }
            out.push_str(&self.text[pos..range.start]);
            out.push_str(&replacement);
            pos = range.end;
        }
        out.push_str(&self.text[pos..]);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "<mujoco>\n  <worldbody>\n    <geom name=\"a\" size=\"1\"/>\n    <body name=\"b\">\n      <site name=\"s\"/>\n    </body>\n    <body name=\"c\"/>\n  </worldbody>\n</mujoco>\n";

    #[test]
    fn removal_takes_the_whole_line_and_nested_edits_with_it() {
        let t = Template::parse("doc.xml", DOC).unwrap();
        let mut out = t.splices();
        out.set_attribute(t.element("site", "s").unwrap(), "size", "2");
        out.remove(t.element("body", "b").unwrap());
        let text = out.finish();
        assert_eq!(
            text,
            "<mujoco>\n  <worldbody>\n    <geom name=\"a\" size=\"1\"/>\n    <body name=\"c\"/>\n  </worldbody>\n</mujoco>\n"
        );
    }

    #[test]
    fn attributes_are_replaced_or_added() {
        let t = Template::parse("doc.xml", DOC).unwrap();
        let mut out = t.splices();
        out.set_attribute(t.element("geom", "a").unwrap(), "size", "3 3 .5");
        out.set_attribute(t.element("body", "c").unwrap(), "pos", "0 1 0");
        let text = out.finish();
        assert!(
            text.contains("<geom name=\"a\" size=\"3 3 .5\"/>"),
            "{text}"
        );
        assert!(text.contains("<body pos=\"0 1 0\" name=\"c\"/>"), "{text}");
    }

    #[test]
    fn children_go_last_even_into_empty_elements() {
        let t = Template::parse("doc.xml", DOC).unwrap();
        let mut out = t.splices();
        out.append_children(t.element("body", "b").unwrap(), "<geom name=\"x\"/>");
        out.append_children(t.element("body", "c").unwrap(), "<geom name=\"y\"/>");
        out.append_children(t.root(), "<sensor/>");
        out.append_children(t.root(), "<actuator/>");
        let text = out.finish();
        let doc = Document::parse(&text).unwrap();
        let last = |name: &str| {
            let body = doc
                .descendants()
                .find(|n| n.attribute("name") == Some(name))
                .unwrap();
            body.children()
                .rfind(|n| n.is_element())
                .unwrap()
                .attribute("name")
        };
        assert_eq!(last("b"), Some("x"));
        assert_eq!(last("c"), Some("y"));
        let tags: Vec<_> = doc
            .root_element()
            .children()
            .filter(|n| n.is_element())
            .map(|n| n.tag_name().name())
            .collect();
        assert_eq!(tags, ["worldbody", "sensor", "actuator"]);
    }

    #[test]
    fn missing_elements_and_bad_xml_are_named() {
        let t = Template::parse("doc.xml", DOC).unwrap();
        let err = t.element("body", "nope").err().unwrap().to_string();
        assert!(
            err.contains("doc.xml") && err.contains("<body name=\"nope\">"),
            "{err}"
        );
        let err = Template::parse("bad.xml", "<mujoco><body></mujoco>")
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("bad.xml") && err.contains("well-formed"),
            "{err}"
        );
    }
}

//! Model edits addressed by field and object name, as the DMC traces record them
//! (`"geom_pos[target]": [x, y, z]`).

use crate::error::{Error, Result};
use crate::model::Model;
use crate::names::ObjKind;

impl Model {
    /// Overwrites the row of `field` that belongs to the object `name`, e.g.
    /// `set_row("geom_pos", "target", &[0.1, 0.0, 0.2])`. `dof_*` fields are addressed
    /// by joint name (the joint's first dof). Supports the fields the DMC tasks edit.
    pub fn set_row(&mut self, field: &str, name: &str, values: &[f64]) -> Result<()> {
        let (kind, width) = match field {
            "body_pos" => (ObjKind::Body, 3),
            "body_quat" => (ObjKind::Body, 4),
            "geom_pos" | "geom_size" => (ObjKind::Geom, 3),
            "geom_rgba" => (ObjKind::Geom, 4),
            "site_pos" | "site_size" => (ObjKind::Site, 3),
            "site_rgba" => (ObjKind::Site, 4),
            "dof_damping" => (ObjKind::Joint, 1),
            "light_pos" | "light_dir" => (ObjKind::Light, 3),
            "mat_rgba" => (ObjKind::Material, 4),
            _ => {
                return Err(Error::UnknownName {
                    kind: "editable model field",
                    name: field.to_string(),
                    known: "body_pos, body_quat, geom_pos, geom_size, geom_rgba, site_pos, site_size, site_rgba, \
                            dof_damping, light_pos, light_dir, mat_rgba"
                        .into(),
                })
            }
        };
        if values.len() != width {
            return Err(Error::BadLength {
                what: "model row",
                got: values.len(),
                expected: width,
            });
        }
        let id = self.id(kind, name)?;
        let row = if field == "dof_damping" {
            self.jnt_dofadr()[id] as usize
        } else {
            id
        };
        let at = row * width..(row + 1) * width;
        match field {
            "body_pos" => self.body_pos_mut()[at].copy_from_slice(values),
            "body_quat" => self.body_quat_mut()[at].copy_from_slice(values),
            "geom_pos" => self.geom_pos_mut()[at].copy_from_slice(values),
            "geom_size" => self.geom_size_mut()[at].copy_from_slice(values),
            "site_pos" => self.site_pos_mut()[at].copy_from_slice(values),
            "site_size" => self.site_size_mut()[at].copy_from_slice(values),
            "dof_damping" => self.dof_damping_mut()[at].copy_from_slice(values),
            "light_pos" => self.light_pos_mut()[at].copy_from_slice(values),
            "light_dir" => self.light_dir_mut()[at].copy_from_slice(values),
            "geom_rgba" => copy_f32(&mut self.geom_rgba_mut()[at], values),
            "site_rgba" => copy_f32(&mut self.site_rgba_mut()[at], values),
            "mat_rgba" => copy_f32(&mut self.mat_rgba_mut()[at], values),
            _ => unreachable!("field list checked above"),
        }
        Ok(())
    }
}

fn copy_f32(dst: &mut [f32], src: &[f64]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s as f32;
    }
}

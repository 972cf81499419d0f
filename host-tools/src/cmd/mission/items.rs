//! The mission items of a QGroundControl `.plan`, as MISSION_ITEM_INT carries them.
use anyhow::{bail, Context};
use mavlink::dialects::common::{MavCmd, MavFrame};
use num_traits::FromPrimitive;
use serde_json::Value;

/// One mission item, as MISSION_ITEM_INT carries it.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// MAV_CMD.
    pub command: MavCmd,
    /// MAV_FRAME (the plan's: MAVLink made the `_INT` twins of the global frames synonyms).
    pub frame: MavFrame,
    /// Params 1 to 4 (a null param is NaN: "use the vehicle's default").
    pub params: [f32; 4],
    /// Latitude, degrees times 1e7.
    pub x: i32,
    /// Longitude, degrees times 1e7.
    pub y: i32,
    /// Altitude, metres in the frame.
    pub z: f32,
    /// Continue to the next item when done.
    pub autocontinue: bool,
}

/// The mission items of a QGroundControl plan document; `file` names it in errors.
pub fn items_of_plan(doc: &Value, file: &str) -> anyhow::Result<Vec<Item>> {
    if doc["fileType"] != "Plan" {
        bail!("{file}: fileType: expected \"Plan\" (a QGroundControl plan)");
    }
    let Some(items) = doc["mission"]["items"].as_array() else {
        bail!("{file}: mission.items: expected an array of mission items");
    };
    let mut out = Vec::with_capacity(items.len());
    for (i, it) in items.iter().enumerate() {
        let at = |field: &str| format!("{file}: mission.items[{i}].{field}");
        if it["type"] != "SimpleItem" {
            bail!(
                "{}: {}: only SimpleItem is uploaded (a survey or other complex item needs QGroundControl)",
                at("type"),
                it["type"]
            );
        }
        let command = it["command"]
            .as_u64()
            .and_then(|c| u32::try_from(c).ok())
            .and_then(MavCmd::from_u32)
            .with_context(|| format!("{}: expected a MAV_CMD number", at("command")))?;
        let frame = it["frame"]
            .as_u64()
            .and_then(|c| u8::try_from(c).ok())
            .and_then(MavFrame::from_u8)
            .with_context(|| format!("{}: expected a MAV_FRAME number", at("frame")))?;
        let params = it["params"]
            .as_array()
            .filter(|p| p.len() == 7)
            .with_context(|| format!("{}: expected 7 params", at("params")))?;
        let num = |k: usize| -> anyhow::Result<f64> {
            match &params[k] {
                Value::Null => Ok(f64::NAN),
                v => v.as_f64().with_context(|| {
                    format!("{}: expected a number or null", at(&format!("params[{k}]")))
                }),
            }
        };
        let deg = |k: usize| -> anyhow::Result<i32> {
            let v = num(k)?;
            let limit = if k == 4 { 90.0 } else { 180.0 };
            if v.is_nan() {
                return Ok(0);
            }
            if v.abs() > limit {
                bail!(
                    "{}: {v}: outside +-{limit} degrees",
                    at(&format!("params[{k}]"))
                );
            }
            Ok((v * 1e7).round() as i32)
        };
        out.push(Item {
            command,
            frame,
            params: [
                num(0)? as f32,
                num(1)? as f32,
                num(2)? as f32,
                num(3)? as f32,
            ],
            x: deg(4)?,
            y: deg(5)?,
            z: num(6)? as f32,
            autocontinue: it["autoContinue"].as_bool().unwrap_or(true),
        });
    }
    Ok(out)
}

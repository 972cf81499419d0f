//! The mission items of a QGroundControl `.plan` (plan version 1, mission version 2), as
//! MISSION_ITEM_INT carries them, each checked once here so the upload cannot send what a
//! vehicle would misread: an empty mission (a MISSION_COUNT of 0 erases the vehicle's), a
//! plan of another format version, an altitude or parameter that no aircraft flies.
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
    /// Altitude, metres in the frame (NaN for a null altitude).
    pub z: f32,
    /// Continue to the next item when done.
    pub autocontinue: bool,
}

/// The plan format version this reads (QGroundControl's `.plan`, `version`).
pub const PLAN_VERSION: u64 = 1;
/// The mission format version inside it (`mission.version`).
pub const MISSION_VERSION: u64 = 2;
/// Altitudes sent, metres: from below the Dead Sea shore to above any UAS ceiling. Outside,
/// the number is a mistake (a unit, a sign, an overflow), not a flight.
pub const ALTITUDE_M: std::ops::RangeInclusive<f64> = -500.0..=10_000.0;

/// The mission items of a QGroundControl plan document; `file` names it in errors.
pub fn items_of_plan(doc: &Value, file: &str) -> anyhow::Result<Vec<Item>> {
    if doc["fileType"] != "Plan" {
        bail!("{file}: fileType: expected \"Plan\" (a QGroundControl plan)");
    }
    if doc["version"].as_u64() != Some(PLAN_VERSION) {
        bail!(
            "{file}: version: {}: expected {PLAN_VERSION} (the QGroundControl plan format this reads)",
            doc["version"]
        );
    }
    if doc["mission"]["version"].as_u64() != Some(MISSION_VERSION) {
        bail!(
            "{file}: mission.version: {}: expected {MISSION_VERSION} (the QGroundControl mission format this reads)",
            doc["mission"]["version"]
        );
    }
    let Some(items) = doc["mission"]["items"].as_array() else {
        bail!("{file}: mission.items: expected an array of mission items");
    };
    if items.is_empty() {
        bail!(
            "{file}: mission.items: no items (an upload of none would erase the vehicle's mission)"
        );
    }
    if items.len() > usize::from(u16::MAX) {
        bail!(
            "{file}: mission.items: {} items, more than MAVLink's 65 535",
            items.len()
        );
    }
    items
        .iter()
        .enumerate()
        .map(|(i, it)| {
            item(it, &|field: &str| {
                format!("{file}: mission.items[{i}].{field}")
            })
        })
        .collect()
}

/// One `SimpleItem`; `at` names a field of it in errors.
fn item(it: &Value, at: &dyn Fn(&str) -> String) -> anyhow::Result<Item> {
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
    let float = |k: usize| -> anyhow::Result<f32> {
        let v = num(k)?;
        if v.abs() > f64::from(f32::MAX) {
            bail!(
                "{}: {}: does not fit MAVLink's 32-bit float",
                at(&format!("params[{k}]")),
                params[k]
            );
        }
        Ok(v as f32)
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
    let z = num(6)?;
    if !z.is_nan() && !ALTITUDE_M.contains(&z) {
        bail!(
            "{}: {}: altitude outside {} to {} m",
            at("params[6]"),
            params[6],
            ALTITUDE_M.start(),
            ALTITUDE_M.end()
        );
    }
    Ok(Item {
        command,
        frame,
        params: [float(0)?, float(1)?, float(2)?, float(3)?],
        x: deg(4)?,
        y: deg(5)?,
        z: z as f32,
        autocontinue: it["autoContinue"].as_bool().unwrap_or(true),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn plan(items: Value) -> Value {
        json!({"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": items}})
    }

    fn waypoint(alt: Value) -> Value {
        json!({"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true,
               "params": [0, 0, 0, null, 40.7, -74.0, alt]})
    }

    fn refused(doc: &Value) -> String {
        format!("{:#}", items_of_plan(doc, "x.plan").unwrap_err())
    }

    #[test]
    fn a_plan_of_one_waypoint_reads() {
        let items = items_of_plan(&plan(json!([waypoint(json!(25))])), "x.plan").unwrap();
        assert_eq!(items.len(), 1);
        assert_eq!(
            (items[0].x, items[0].y, items[0].z),
            (407_000_000, -740_000_000, 25.0)
        );
        assert!(items[0].params[3].is_nan());
    }

    #[test]
    fn an_empty_mission_is_refused_naming_the_file() {
        let e = refused(&plan(json!([])));
        assert!(e.starts_with("x.plan: mission.items: no items"), "{e}");
    }

    #[test]
    fn altitudes_no_aircraft_flies_are_refused_naming_item_and_field() {
        for alt in [1e30, -1e6, 10_000.5, -500.5] {
            let doc = plan(json!([waypoint(json!(25)), waypoint(json!(alt))]));
            let e = refused(&doc);
            assert!(
                e.starts_with("x.plan: mission.items[1].params[6]: ")
                    && e.contains("altitude outside -500 to 10000 m"),
                "{alt}: {e}"
            );
        }
        for alt in [-500.0, 0.0, 10_000.0] {
            items_of_plan(&plan(json!([waypoint(json!(alt))])), "x.plan").unwrap();
        }
    }

    #[test]
    fn a_param_beyond_float32_is_refused() {
        let mut w = waypoint(json!(25));
        w["params"][0] = json!(1e300);
        let e = refused(&plan(json!([w])));
        assert!(
            e.contains("mission.items[0].params[0]: 1e+300: does not fit"),
            "{e}"
        );
    }

    #[test]
    fn other_format_versions_are_refused_naming_the_field() {
        let mut doc = plan(json!([waypoint(json!(25))]));
        doc["version"] = json!(99);
        assert!(refused(&doc).starts_with("x.plan: version: 99: expected 1"));
        doc["version"] = json!(1);
        doc["mission"]["version"] = json!(3);
        assert!(refused(&doc).starts_with("x.plan: mission.version: 3: expected 2"));
        doc["mission"].as_object_mut().unwrap().remove("version");
        assert!(refused(&doc).starts_with("x.plan: mission.version: null: expected 2"));
    }
}

//! URDF `<transmission>` elements → the actuators' reflected inertia
//! ([`crate::model::Joint::armature`]).
//!
//! A geared drive adds its rotor's inertia times the square of the gear ratio to the joint it
//! moves: on Atalante, ≈100:1 gearboxes except at the ankles (thesis §2.1.1), which is what lets
//! "independent high-gain PD controllers" work (thesis §1.2.2). URDF has no inertia field for
//! it; this reads the transmission format of ROS and the rotor inertia as Drake writes it:
//!
//! ```xml
//! <transmission name="left_knee_transmission">
//!   <type>transmission_interface/SimpleTransmission</type>
//!   <joint name="left_knee"/>
//!   <actuator name="left_knee_motor">
//!     <mechanicalReduction>100</mechanicalReduction>   <!-- or <drake:gear_ratio value="100"/> -->
//!     <drake:rotor_inertia value="1e-4"/>               <!-- kg m² -->
//!   </actuator>
//! </transmission>
//! ```
//!
//! `armature = rotor_inertia · gear_ratio²`. A transmission without a rotor inertia adds
//! nothing. `mechanicalReduction` may also sit directly under `<transmission>` (the older ROS
//! format). Geometry, hardware interfaces and every other element are ignored.

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use crate::error::ModelError;

/// One `<transmission>`: the joint it drives and its actuator's figures.
#[derive(Clone, Debug, PartialEq)]
pub struct Transmission {
    /// The `name` attribute (`transmission #k` if it has none).
    pub name: String,
    pub joint: String,
    /// Gear ratio N (1 when not given).
    pub gear_ratio: f64,
    /// Rotor inertia J (kg m², 0 when not given).
    pub rotor_inertia: f64,
}

impl Transmission {
    /// Reflected inertia `J N²` seen at the joint.
    pub fn armature(&self) -> f64 {
        self.rotor_inertia * self.gear_ratio * self.gear_ratio
    }
}

#[derive(Default)]
struct Partial {
    name: String,
    joint: Option<String>,
    gear_ratio: Option<f64>,
    rotor_inertia: Option<f64>,
}

/// Every `<transmission>` of the URDF text, in file order. `origin` names the file in errors.
pub fn parse_transmissions(text: &str, origin: &str) -> Result<Vec<Transmission>, ModelError> {
    let malformed = |message: String| ModelError::Malformed { path: origin.to_string(), message };
    let mut reader = Reader::from_str(text);
    let mut out = Vec::new();
    let mut current: Option<Partial> = None;
    // The element whose text is being read (`mechanicalReduction`), inside a transmission.
    let mut reading_reduction = false;
    let mut count = 0usize;
    loop {
        let event = reader
            .read_event()
            .map_err(|e| malformed(format!("XML error at byte {}: {e}", reader.error_position())))?;
        match event {
            Event::Eof => break,
            Event::Start(e) if e.name().as_ref() == b"transmission" && current.is_none() => {
                count += 1;
                let name = attribute(&e, b"name", origin)?.unwrap_or_else(|| format!("transmission #{count}"));
                current = Some(Partial { name, ..Partial::default() });
            }
            Event::Empty(e) if e.name().as_ref() == b"transmission" && current.is_none() => {
                count += 1;
                let name = attribute(&e, b"name", origin)?.unwrap_or_else(|| format!("transmission #{count}"));
                out.push(finish(Partial { name, ..Partial::default() }, origin)?);
            }
            Event::Start(e) | Event::Empty(e) if current.is_some() => {
                let t = current.as_mut().expect("checked");
                match e.name().as_ref() {
                    b"joint" => {
                        let Some(j) = attribute(&e, b"name", origin)? else {
                            return Err(malformed(format!("transmission `{}`: <joint> without a name", t.name)));
                        };
                        if let Some(first) = &t.joint {
                            return Err(malformed(format!(
                                "transmission `{}` drives two joints, `{first}` and `{j}` (one per transmission)",
                                t.name
                            )));
                        }
                        t.joint = Some(j);
                    }
                    b"mechanicalReduction" => reading_reduction = true,
                    b"drake:gear_ratio" => t.gear_ratio = Some(value(&e, &t.name, "drake:gear_ratio", origin)?),
                    b"drake:rotor_inertia" => {
                        t.rotor_inertia = Some(value(&e, &t.name, "drake:rotor_inertia", origin)?)
                    }
                    _ => {}
                }
            }
            Event::Text(x) if reading_reduction => {
                let t = current.as_mut().expect("reading inside a transmission");
                let s = x.decode().map_err(|e| malformed(format!("transmission `{}`: {e}", t.name)))?;
                t.gear_ratio = Some(number(s.trim(), &t.name, "mechanicalReduction", origin)?);
            }
            Event::End(e) if current.is_some() => match e.name().as_ref() {
                b"mechanicalReduction" => reading_reduction = false,
                b"transmission" => out.push(finish(current.take().expect("checked"), origin)?),
                _ => {}
            },
            _ => {}
        }
    }
    if let Some(t) = current {
        return Err(malformed(format!("transmission `{}` is not closed", t.name)));
    }
    Ok(out)
}

fn finish(t: Partial, origin: &str) -> Result<Transmission, ModelError> {
    let Some(joint) = t.joint else {
        return Err(ModelError::Malformed {
            path: origin.to_string(),
            message: format!("transmission `{}` names no <joint>", t.name),
        });
    };
    Ok(Transmission {
        name: t.name,
        joint,
        gear_ratio: t.gear_ratio.unwrap_or(1.0),
        rotor_inertia: t.rotor_inertia.unwrap_or(0.0),
    })
}

pub(crate) fn attribute(e: &BytesStart<'_>, key: &[u8], origin: &str) -> Result<Option<String>, ModelError> {
    let malformed = |message: String| ModelError::Malformed { path: origin.to_string(), message };
    match e.try_get_attribute(key) {
        Ok(Some(a)) => a
            .unescape_value()
            .map(|v| Some(v.into_owned()))
            .map_err(|err| malformed(format!("attribute `{}`: {err}", String::from_utf8_lossy(key)))),
        Ok(None) => Ok(None),
        Err(err) => Err(malformed(format!("attribute `{}`: {err}", String::from_utf8_lossy(key)))),
    }
}

fn value(e: &BytesStart<'_>, transmission: &str, element: &str, origin: &str) -> Result<f64, ModelError> {
    match attribute(e, b"value", origin)? {
        Some(v) => number(v.trim(), transmission, element, origin),
        None => Err(ModelError::Malformed {
            path: origin.to_string(),
            message: format!("transmission `{transmission}`: <{element}> without a `value`"),
        }),
    }
}

/// A finite number; a rotor inertia must be ≥ 0 and a gear ratio non-zero (its sign, a
/// direction reversal in ROS, does not change the reflected inertia).
fn number(s: &str, transmission: &str, element: &str, origin: &str) -> Result<f64, ModelError> {
    let bad = |why: &str| ModelError::Malformed {
        path: origin.to_string(),
        message: format!("transmission `{transmission}`: <{element}> `{s}` {why}"),
    };
    let x: f64 = s.parse().map_err(|_| bad("is not a number"))?;
    if !x.is_finite() {
        return Err(bad("is not finite"));
    }
    if element.ends_with("rotor_inertia") && x < 0.0 {
        return Err(bad("is negative"));
    }
    if !element.ends_with("rotor_inertia") && x == 0.0 {
        return Err(bad("is zero"));
    }
    Ok(x)
}

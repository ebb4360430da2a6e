//! `modelDescription.xml` of each FMU, generated from the variable tables and the models' start
//! values so that the description and the binary cannot disagree.

use crate::vars::{table, Causality, Type};
use crate::{new_model, Kind};
use std::fmt::Write;

/// Units used by the tables, as SI base-unit exponents (kg, m, s, rad).
const UNITS: &[(&str, [i32; 4])] = &[
    ("m", [0, 1, 0, 0]),
    ("s", [0, 0, 1, 0]),
    ("kg", [1, 0, 0, 0]),
    ("rad", [0, 0, 0, 1]),
    ("m/s", [0, 1, -1, 0]),
    ("m/s2", [0, 1, -2, 0]),
    ("rad/s", [0, 0, -1, 1]),
    ("N.m", [1, 2, -2, 0]),
    ("kg.m2", [1, 2, 0, 0]),
    ("1/m", [0, -1, 0, 0]),
    ("s/m", [0, -1, 1, 0]),
    ("rad.s2/m", [0, -1, 2, 1]),
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A Real start value that reads back exactly.
fn real(x: f64) -> String {
    format!("{x:?}")
}

/// The model description of `kind`.
pub fn model_description(kind: Kind) -> String {
    description(kind, kind.guid())
}

/// The model description with `guid` (empty when the GUID itself is being derived from it).
pub(crate) fn description(kind: Kind, guid: &str) -> String {
    let vars = table(kind);
    let model = new_model(kind);
    let (name, description, stop) = match kind {
        Kind::Controller => (
            "evsc_controller",
            "evsc stability controller for a four-in-wheel-motor EV: safety-requirements-adaptive two-layer NMPC (Liu et al., IEEE TTE 2024). Inputs are the vehicle states, or (inputs = 1) the production sensors, from which it estimates speed, sideslip and friction; outputs the four additional motor torques. ISO 8855 axes, SI units.",
            11.0,
        ),
        Kind::Plant => (
            "evsc_plant",
            "evsc vehicle plant: two-track EV with four in-wheel motors, Magic Formula tires with relaxation, load transfer. ISO 8855 axes, SI units.",
            11.0,
        ),
    };
    let mut x = String::new();
    let w = &mut x;
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{}" description="{}" author="evsc" version="{}" generationTool="evsc {}" variableNamingConvention="flat" numberOfEventIndicators="0">"#,
        guid,
        escape(description),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#,
        kind.model_identifier()
    );
    let _ = writeln!(w, "  <UnitDefinitions>");
    for (u, [kg, m, s, rad]) in UNITS.iter().filter(|(u, _)| vars.iter().any(|v| v.unit == *u)) {
        let mut base = String::new();
        for (k, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if *e != 0 {
                let _ = write!(base, r#" {k}="{e}""#);
            }
        }
        let _ = writeln!(w, r#"    <Unit name="{u}"><BaseUnit{base}/></Unit>"#);
    }
    let _ = writeln!(w, "  </UnitDefinitions>");
    let _ = writeln!(w, "  <LogCategories>");
    for c in ["logStatusWarning", "logStatusError", "logAll"] {
        let _ = writeln!(w, r#"    <Category name="{c}"/>"#);
    }
    let _ = writeln!(w, "  </LogCategories>");
    let _ = writeln!(w, r#"  <DefaultExperiment startTime="0.0" stopTime="{stop:?}" stepSize="0.01"/>"#);
    let _ = writeln!(w, "  <ModelVariables>");
    for (i, v) in vars.iter().enumerate() {
        let (causality, variability, initial) = match (v.causality, v.ty) {
            (Causality::Input, Type::Real) => ("input", "continuous", ""),
            (Causality::Input, _) => ("input", "discrete", ""),
            // Held between samples (controller) or communication points (plant).
            (Causality::Output, _) => ("output", "discrete", ""),
            (Causality::Parameter, _) => ("parameter", "fixed", r#" initial="exact""#),
        };
        let start = match (v.causality, v.ty) {
            (Causality::Output, _) => String::new(),
            (_, Type::Real) => format!(r#" start="{}""#, real(model.get_real(v.vr).unwrap_or(0.0))),
            (_, Type::Integer) => format!(r#" start="{}""#, model.get_integer(v.vr).unwrap_or(0)),
            (_, Type::String) => {
                format!(r#" start="{}""#, escape(&model.get_string(v.vr).unwrap_or_default()))
            }
        };
        let mut unit = if v.unit.is_empty() || v.ty != Type::Real {
            String::new()
        } else {
            format!(r#" unit="{}""#, v.unit)
        };
        if let Some((lo, hi)) = crate::vars::range(kind, v.name) {
            let _ = match v.ty {
                Type::Integer => write!(unit, r#" min="{}" max="{}""#, lo as i64, hi as i64),
                _ => write!(unit, r#" min="{}" max="{}""#, real(lo), real(hi)),
            };
        }
        let ty = match v.ty {
            Type::Real => "Real",
            Type::Integer => "Integer",
            Type::String => "String",
        };
        let _ = writeln!(
            w,
            r#"    <!-- {} --><ScalarVariable name="{}" valueReference="{}" causality="{causality}" variability="{variability}"{initial} description="{}"><{ty}{start}{unit}/></ScalarVariable>"#,
            i + 1,
            v.name,
            v.vr,
            escape(v.description)
        );
    }
    let _ = writeln!(w, "  </ModelVariables>");
    let _ = writeln!(w, "  <ModelStructure>");
    let outputs: Vec<usize> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i + 1)
        .collect();
    let _ = writeln!(w, "    <Outputs>");
    // No direct feedthrough: outputs change only in fmi2DoStep, so a loop through an FMU is not
    // an algebraic loop.
    for i in &outputs {
        let _ = writeln!(w, r#"      <Unknown index="{i}" dependencies=""/>"#);
    }
    let _ = writeln!(w, "    </Outputs>");
    let _ = writeln!(w, "    <InitialUnknowns>");
    for i in &outputs {
        let _ = writeln!(w, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(w, "    </InitialUnknowns>");
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    x
}

/// The FMI 3.0 model description of `kind`: the same variables as [`model_description`] in FMI 3.0
/// types (Real → Float64, Integer → Int32, String → String), the same `instantiationToken` as the
/// FMI 2.0 GUID (the interface is the same), and the controller's sample period `Ts` (its start
/// value) as `fixedInternalStepSize`; the plant declares its RK4 `step`.
pub fn model_description3(kind: Kind) -> String {
    let vars = table(kind);
    let model = new_model(kind);
    let fmi2 = description(kind, kind.guid());
    // The model's description and stop time are the FMI 2.0 one's.
    let attr = |name: &str| -> String {
        let key = format!(" {name}=\"");
        let i = fmi2.find(&key).map(|i| i + key.len()).unwrap_or(0);
        fmi2[i..].split('"').next().unwrap_or("").to_string()
    };
    let fixed_step = match kind {
        Kind::Controller => model.get_real(crate::vars::C_TS).unwrap_or(0.01),
        Kind::Plant => model.get_real(crate::vars::P_STEP).unwrap_or(0.001),
    };
    let mut x = String::new();
    let w = &mut x;
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="{}" instantiationToken="{}" description="{}" author="evsc" version="{}" generationTool="evsc {}" variableNamingConvention="flat">"#,
        kind.model_identifier(),
        kind.guid(),
        attr("description"),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" fixedInternalStepSize="{}" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>"#,
        kind.model_identifier(),
        real(fixed_step),
    );
    // Units and log categories as in FMI 2.0.
    let start = fmi2.find("  <UnitDefinitions>").unwrap_or(0);
    let end = fmi2.find("  <DefaultExperiment").unwrap_or(start);
    w.push_str(&fmi2[start..end]);
    let _ = writeln!(
        w,
        r#"  <DefaultExperiment startTime="0.0" stopTime="{}" stepSize="0.01"/>"#,
        attr("stopTime")
    );
    let _ = writeln!(w, "  <ModelVariables>");
    let _ = writeln!(
        w,
        r#"    <Float64 name="time" valueReference="{}" description="simulation time" causality="independent" variability="continuous" unit="s"/>"#,
        crate::vars::TIME_VR
    );
    for v in vars {
        let (causality, variability, initial) = match (v.causality, v.ty) {
            (Causality::Input, Type::Real) => ("input", "continuous", ""),
            (Causality::Input, _) => ("input", "discrete", ""),
            (Causality::Output, _) => ("output", "discrete", ""),
            (Causality::Parameter, _) => ("parameter", "fixed", r#" initial="exact""#),
        };
        let ty = match v.ty {
            Type::Real => "Float64",
            Type::Integer => "Int32",
            Type::String => "String",
        };
        let mut attrs = String::new();
        if v.ty == Type::Real && !v.unit.is_empty() {
            let _ = write!(attrs, r#" unit="{}""#, v.unit);
        }
        if let Some((lo, hi)) = crate::vars::range(kind, v.name) {
            let _ = match v.ty {
                Type::Integer => write!(attrs, r#" min="{}" max="{}""#, lo as i64, hi as i64),
                _ => write!(attrs, r#" min="{}" max="{}""#, real(lo), real(hi)),
            };
        }
        let head = format!(
            r#"    <{ty} name="{}" valueReference="{}" description="{}" causality="{causality}" variability="{variability}"{initial}"#,
            v.name,
            v.vr,
            escape(v.description)
        );
        let _ = match (v.causality, v.ty) {
            (Causality::Output, _) => writeln!(w, "{head}{attrs}/>"),
            (_, Type::Real) => {
                writeln!(w, r#"{head} start="{}"{attrs}/>"#, real(model.get_real(v.vr).unwrap_or(0.0)))
            }
            (_, Type::Integer) => {
                writeln!(w, r#"{head} start="{}"{attrs}/>"#, model.get_integer(v.vr).unwrap_or(0))
            }
            (_, Type::String) => writeln!(
                w,
                r#"{head}{attrs}><Start value="{}"/></{ty}>"#,
                escape(&model.get_string(v.vr).unwrap_or_default())
            ),
        };
    }
    let _ = writeln!(w, "  </ModelVariables>");
    let _ = writeln!(w, "  <ModelStructure>");
    let outputs = vars.iter().filter(|v| v.causality == Causality::Output);
    // No direct feedthrough, as in FMI 2.0.
    for v in outputs.clone() {
        let _ = writeln!(w, r#"    <Output valueReference="{}" dependencies=""/>"#, v.vr);
    }
    for v in outputs {
        let _ = writeln!(w, r#"    <InitialUnknown valueReference="{}"/>"#, v.vr);
    }
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    x
}

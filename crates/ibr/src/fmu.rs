//! The interface of an exported inverter FMU (`gain-cert export-fmu`, library
//! `sei-ibr-fmu`): value references, names and the FMI 2.0 model description. Declared here,
//! where both the exporter and the library see it.

use crate::IbrParams;

/// Input i_od: terminal current into the inverter, own d-q frame (A).
pub const VR_I_OD: u32 = 1;
/// Input i_oq.
pub const VR_I_OQ: u32 = 2;
/// Output v_od: terminal (filter capacitor) voltage, own frame (V).
pub const VR_V_OD: u32 = 3;
/// Output v_oq.
pub const VR_V_OQ: u32 = 4;
/// Output ω_n: the frame's frequency (rad/s).
pub const VR_OMEGA: u32 = 5;
/// Boolean parameter `emt_time_scale`: hold the slow states (the seed's certified model).
pub const VR_EMT: u32 = 6;
/// Three-phase port inputs i_a, i_b, i_c: the terminal currents into the inverter (A),
/// value references `VR_I_ABC..VR_I_ABC + 3`.
pub const VR_I_ABC: u32 = 11;
/// Three-phase port outputs v_a, v_b, v_c: the terminal (filter capacitor) voltages (V).
pub const VR_V_ABC: u32 = 14;
/// State k has value reference `VR_STATE + k`.
pub const VR_STATE: u32 = 100;
/// The derivative of state k has value reference `VR_DER + k`.
pub const VR_DER: u32 = 200;

/// The port an exported FMU offers (`specs/formats/fmu-port.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Port {
    /// `i_od`, `i_oq` in; `v_od`, `v_oq`, `omega` out; model exchange and co-simulation.
    Dq,
    /// `i_a`, `i_b`, `i_c` in; `v_a`, `v_b`, `v_c`, `omega` out; co-simulation only (an EMT
    /// model as a PSCAD- or Simulink-style tool exports it): the frame angle is a state.
    Abc,
}

/// Who an export is for (`gain-cert export-fmu --for`): what its FMU exposes beyond the
/// port's input–output behaviour, which every export reveals (γ is a property of it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Audience {
    /// The default for shipping: co-simulation only. The model description declares no
    /// model exchange, no directional derivatives, no state or derivative variables and no
    /// FMU-state serialisation, and the library refuses every call that would read them.
    Operator,
    /// The manufacturer's own use (`gain-cert model --fmu` linearises it): model exchange
    /// with named states and exact directional derivatives, so (A, B, C) are recoverable.
    /// d-q port only.
    Certification,
}

impl Audience {
    /// The name `--for` takes.
    pub fn name(self) -> &'static str {
        match self {
            Audience::Operator => "operator",
            Audience::Certification => "certification",
        }
    }
}

/// The payload's first line: its format, port and audience (then the parameter file).
fn header(port: Port, audience: Audience) -> String {
    let port = match port {
        Port::Dq => "dq",
        Port::Abc => "abc",
    };
    format!("sei-ibr-fmu/2 port={port} for={}\n", audience.name())
}

/// The payload of an export: [`header`], then the parameter file's JSON. The
/// three-phase port is for operators only (nothing is certified on it).
pub fn payload(port: Port, audience: Audience, params_json: &[u8]) -> Option<Vec<u8>> {
    if port == Port::Abc && audience == Audience::Certification {
        return None;
    }
    let mut p = header(port, audience).into_bytes();
    p.extend_from_slice(params_json);
    Some(p)
}

/// The port, the audience and the parameter file's JSON of a payload ([`payload`]'s
/// inverse; `None`: not a payload of this format).
pub fn split_payload(payload: &[u8]) -> Option<(Port, Audience, &[u8])> {
    for port in [Port::Dq, Port::Abc] {
        for audience in [Audience::Operator, Audience::Certification] {
            if let Some(rest) = payload.strip_prefix(header(port, audience).as_bytes()) {
                return Some((port, audience, rest));
            }
        }
    }
    None
}

/// The model identifier (the shared library's base name).
pub const MODEL_IDENTIFIER: &str = "sei_inverter";

/// The FMU's states: the inverter block of the simulator without the frame angle δ
/// (`grid_sim::layout`; the library's tests check the two agree).
pub fn state_names(p: &IbrParams) -> &'static [&'static str] {
    match p {
        IbrParams::Gfm(_) => &[
            "P", "Q", "phi_d", "phi_q", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq",
        ],
        IbrParams::Gfl(_) => &["eta", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq"],
    }
}

/// The FMI 2.0 `modelDescription.xml` of an exported inverter on `port` for `audience`.
/// `token` is the instantiation token the library checks (`crate::embed::token`).
pub fn model_description(
    p: &IbrParams,
    model_name: &str,
    token: &str,
    port: Port,
    audience: Audience,
) -> String {
    let (variables, structure, interfaces) = match (port, audience) {
        (Port::Dq, Audience::Certification) => dq_variables(p),
        (Port::Dq, Audience::Operator) => dq_operator_variables(),
        (Port::Abc, _) => abc_variables(),
    };
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{token}" generationTool="sei-toolkit gain-cert export-fmu" numberOfEventIndicators="0" variableNamingConvention="flat">
{interfaces}  <UnitDefinitions>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="0.1" stepSize="1e-4"/>
  <ModelVariables>
{variables}  </ModelVariables>
  <ModelStructure>
{structure}  </ModelStructure>
</fmiModelDescription>
"#,
        name = sei_io::text::xml(model_name),
        token = sei_io::text::xml(token),
    )
}

fn emt_variable() -> String {
    format!(
        r#"    <ScalarVariable name="emt_time_scale" valueReference="{VR_EMT}" causality="parameter" variability="fixed" initial="exact" description="hold the slow states (power filters, PLL integrator): the EMT-time-scale model the seed certifies"><Boolean start="false"/></ScalarVariable>
"#
    )
}

fn unknowns(tag: &str, indices: impl Iterator<Item = usize>) -> String {
    let mut s = format!("    <{tag}>\n");
    for i in indices {
        s.push_str(&format!("      <Unknown index=\"{i}\"/>\n"));
    }
    s.push_str(&format!("    </{tag}>\n"));
    s
}

/// The d-q port's five variables, value references 1 to 5 (indices 1 to 5).
fn port_variables() -> String {
    format!(
        r#"    <ScalarVariable name="i_od" valueReference="{VR_I_OD}" causality="input" variability="continuous" description="terminal current into the inverter, own d-q frame"><Real unit="A" start="0"/></ScalarVariable>
    <ScalarVariable name="i_oq" valueReference="{VR_I_OQ}" causality="input" variability="continuous"><Real unit="A" start="0"/></ScalarVariable>
    <ScalarVariable name="v_od" valueReference="{VR_V_OD}" causality="output" variability="continuous" initial="calculated" description="terminal voltage, own d-q frame"><Real unit="V"/></ScalarVariable>
    <ScalarVariable name="v_oq" valueReference="{VR_V_OQ}" causality="output" variability="continuous" initial="calculated"><Real unit="V"/></ScalarVariable>
    <ScalarVariable name="omega" valueReference="{VR_OMEGA}" causality="output" variability="continuous" initial="calculated" description="frequency of the inverter's frame"><Real unit="rad/s"/></ScalarVariable>
"#
    )
}

/// The d-q port's variables (the states and their derivatives too), model structure and
/// interfaces.
fn dq_variables(p: &IbrParams) -> (String, String, String) {
    let esc = sei_io::text::xml;
    let states = state_names(p);
    let mut v = port_variables();
    let mut push = |s: String| v.push_str(&s);
    push(emt_variable());
    for (k, s) in states.iter().enumerate() {
        push(format!(
            "    <ScalarVariable name=\"x.{}\" valueReference=\"{}\" causality=\"local\" variability=\"continuous\" initial=\"calculated\"><Real/></ScalarVariable>\n",
            esc(s),
            VR_STATE + k as u32
        ));
    }
    let first_state = 7;
    for (k, s) in states.iter().enumerate() {
        push(format!(
            "    <ScalarVariable name=\"der(x.{})\" valueReference=\"{}\" causality=\"local\" variability=\"continuous\" initial=\"calculated\"><Real derivative=\"{}\"/></ScalarVariable>\n",
            esc(s),
            VR_DER + k as u32,
            first_state + k
        ));
    }
    let n = states.len();
    let structure = unknowns("Outputs", 3..=5)
        + &unknowns("Derivatives", first_state + n..first_state + 2 * n)
        + &unknowns(
            "InitialUnknowns",
            (3..=5).chain(first_state..first_state + 2 * n),
        );
    let interfaces = format!(
        r#"  <ModelExchange modelIdentifier="{MODEL_IDENTIFIER}" providesDirectionalDerivative="true" completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" providesDirectionalDerivative="true"/>
"#
    );
    (v, structure, interfaces)
}

/// The d-q port's variables for an operator: the port and `emt_time_scale` only, and the
/// co-simulation interface without directional derivatives.
fn dq_operator_variables() -> (String, String, String) {
    let mut v = port_variables();
    v.push_str(&emt_variable());
    let structure = unknowns("Outputs", 3..=5) + &unknowns("InitialUnknowns", 3..=5);
    let interfaces = format!(
        "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"true\"/>\n"
    );
    (v, structure, interfaces)
}

/// The three-phase port's variables (inputs and outputs: the states stay hidden, as an EMT
/// tool's export hides them, and there is no `emt_time_scale`: nothing is certified on this
/// port, and a run must not hold the slow states), model structure and interface.
fn abc_variables() -> (String, String, String) {
    let mut v = String::new();
    for (k, ph) in ["a", "b", "c"].iter().enumerate() {
        v.push_str(&format!(
            "    <ScalarVariable name=\"i_{ph}\" valueReference=\"{}\" causality=\"input\" variability=\"continuous\" description=\"terminal current into the inverter, phase {ph}\"><Real unit=\"A\" start=\"0\"/></ScalarVariable>\n",
            VR_I_ABC + k as u32
        ));
    }
    for (k, ph) in ["a", "b", "c"].iter().enumerate() {
        v.push_str(&format!(
            "    <ScalarVariable name=\"v_{ph}\" valueReference=\"{}\" causality=\"output\" variability=\"continuous\" initial=\"calculated\" description=\"terminal voltage, phase {ph}\"><Real unit=\"V\"/></ScalarVariable>\n",
            VR_V_ABC + k as u32
        ));
    }
    v.push_str(&format!(
        r#"    <ScalarVariable name="omega" valueReference="{VR_OMEGA}" causality="output" variability="continuous" initial="calculated" description="frequency of the inverter's control frame"><Real unit="rad/s"/></ScalarVariable>
"#
    ));
    let structure = unknowns("Outputs", 4..=7) + &unknowns("InitialUnknowns", 4..=7);
    let interfaces = format!(
        "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"true\"/>\n"
    );
    (v, structure, interfaces)
}

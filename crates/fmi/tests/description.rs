//! `modelDescription.xml` parsing: what is read, and what is refused with the field named.

use sei_fmi::description::{parse, Dimension, Type, Version};
use sei_fmi::port::check_dq_port;
use std::collections::HashMap;
use std::path::Path;

fn example() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/fuzz/dq-port.fmi3.xml"),
    )
    .expect("example")
}

fn err(text: &str) -> String {
    parse(Path::new("x.fmu"), text)
        .expect_err("refused")
        .to_string()
}

#[test]
fn the_d_q_port_example_parses_and_passes_the_port_check() {
    let d = parse(Path::new("x.fmu"), &example()).expect("parse");
    assert_eq!(d.version, Version::Fmi3);
    assert_eq!(
        d.model_exchange
            .as_ref()
            .map(|m| m.model_identifier.as_str()),
        Some("example_inverter")
    );
    let x = d.variable("x").expect("x");
    assert_eq!(x.dimensions, vec![Dimension::Variable(9)]);
    assert_eq!(d.variable("nx").map(|v| v.ty), Some(Type::Integer));
    assert_eq!(d.derivatives, vec![8]);
    assert_eq!(d.outputs, vec![3, 4, 5]);
    let names = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let ext = HashMap::from([(9u32, 13u64)]);
    assert!(check_dq_port(
        &d,
        &names(&["i_od", "i_oq"]),
        &names(&["v_od", "v_oq"]),
        &ext
    )
    .is_empty());
    assert_eq!(d.size_of(x, &|vr| ext.get(&vr).copied()), Some(13));
}

#[test]
fn malformed_descriptions_are_refused_naming_the_field() {
    let e = example();
    let dup = e.replace("name=\"i_oq\"", "name=\"i_od\"");
    assert!(
        err(&dup).contains("\"i_od\" is declared twice"),
        "{}",
        err(&dup)
    );
    let v1 = e.replace("fmiVersion=\"3.0\"", "fmiVersion=\"1.0\"");
    assert!(
        err(&v1).contains("fmiModelDescription.fmiVersion"),
        "{}",
        err(&v1)
    );
    let dangling = e.replace("derivative=\"7\"", "derivative=\"70\"");
    assert!(
        err(&dangling).contains("points at 70"),
        "{}",
        err(&dangling)
    );
    let bad_vr = e.replace("valueReference=\"5\"", "valueReference=\"-5\"");
    assert!(err(&bad_vr).contains("valueReference"), "{}", err(&bad_vr));
    let no_iface = e
        .replace("<ModelExchange modelIdentifier=\"example_inverter\" providesDirectionalDerivatives=\"false\"/>", "")
        .replace("<CoSimulation modelIdentifier=\"example_inverter\" canHandleVariableCommunicationStepSize=\"true\"/>", "");
    assert!(
        err(&no_iface).contains("neither <ModelExchange> nor <CoSimulation>"),
        "{}",
        err(&no_iface)
    );
    assert!(err("<fmiModelDescription").contains("not well-formed XML"));
    // The model identifier names the library's file: a path is refused.
    let escape = e.replace(
        "modelIdentifier=\"example_inverter\" providesDirectionalDerivatives",
        "modelIdentifier=\"../../lib/x\" providesDirectionalDerivatives",
    );
    assert!(
        err(&escape).contains("ModelExchange.modelIdentifier")
            && err(&escape).contains("not a C identifier"),
        "{}",
        err(&escape)
    );
    let bad_bool = e.replace(
        "providesDirectionalDerivatives=\"false\"",
        "providesDirectionalDerivatives=\"yes\"",
    );
    assert!(
        err(&bad_bool).contains("is not a boolean"),
        "{}",
        err(&bad_bool)
    );
}

/// FMI 2.0 aliases share a value reference: an alias listed before the derivative variable
/// does not hide which state the derivative is of.
#[test]
fn an_alias_before_a_derivative_does_not_hide_its_state() {
    let text = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Alias" guid="{1}">
  <ModelExchange modelIdentifier="alias"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="1" causality="local"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="xdot_alias" valueReference="2" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="2" causality="local"><Real derivative="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/></Outputs>
    <Derivatives><Unknown index="3"/></Derivatives>
  </ModelStructure>
</fmiModelDescription>"#;
    let d = parse(Path::new("alias.fmu"), text).expect("an alias is legal");
    assert_eq!(d.derivatives, vec![2]);
    assert_eq!(d.derivative(2).and_then(|v| v.derivative_of), Some(1));
}

/// A minimal FMI 2.0 description with `inner` inside `<VendorAnnotations>`.
fn with_annotation(inner: &str) -> String {
    format!(
        r#"<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="m" guid="g"><CoSimulation modelIdentifier="m"/><VendorAnnotations>{inner}</VendorAnnotations><ModelVariables/></fmiModelDescription>"#
    )
}

#[test]
fn elements_nested_past_the_limit_are_refused_before_the_parser_recurses() {
    // 20 000 nested elements (4.4 KB compressed in the reproducer) overflowed the stack.
    let deep = "<a>".repeat(20_000) + &"</a>".repeat(20_000);
    let e = err(&with_annotation(&deep));
    assert!(e.contains("nest deeper than 128 levels"), "{e}");
    // At the limit it parses: 3 levels are the document's own.
    let ok = "<a>".repeat(125) + &"</a>".repeat(125);
    parse(Path::new("x.fmu"), &with_annotation(&ok)).expect("125 nested annotations");
    // Markup inside comments, CDATA, quoted attributes and empty elements is not nesting.
    let hidden = format!(
        "<!--{}--><![CDATA[{}]]><t v=\"{}\"/>{}",
        "<a>".repeat(20_000),
        "<a>".repeat(20_000),
        "&lt;a&gt;".repeat(10),
        "<e/>".repeat(20_000)
    );
    parse(Path::new("x.fmu"), &with_annotation(&hidden)).expect("no nesting");
    assert_eq!(sei_fmi::description::too_deep("<a b='>'><c>", 1), Some(9));
}

#[test]
fn eighty_thousand_states_are_indexed_by_value_reference() {
    // The reproducer's 80 000-state description took 36 s with a linear scan a derivative.
    let n = 80_000;
    let mut vars = String::new();
    for i in 0..n {
        vars += &format!(
            r#"<ScalarVariable name="x{i}" valueReference="{i}"><Real/></ScalarVariable>"#
        );
    }
    for i in 0..n {
        vars += &format!(
            r#"<ScalarVariable name="der(x{i})" valueReference="{}"><Real derivative="{}"/></ScalarVariable>"#,
            n + i,
            i + 1
        );
    }
    let ders: String = (0..n)
        .map(|i| format!(r#"<Unknown index="{}"/>"#, n + i + 1))
        .collect();
    let text = format!(
        r#"<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="m" guid="g"><ModelExchange modelIdentifier="m"/><ModelVariables>{vars}</ModelVariables><ModelStructure><Derivatives>{ders}</Derivatives></ModelStructure></fmiModelDescription>"#
    );
    let d = parse(Path::new("x.fmu"), &text).expect("parse");
    assert_eq!(d.derivatives.len(), n);
    assert_eq!(
        d.derivative(2 * n as u32 - 1).expect("last").name,
        "der(x79999)"
    );
    assert_eq!(d.variable("x41234").expect("x41234").vr, 41_234);
}

#[test]
fn an_fmu_with_more_states_than_the_limit_is_refused_before_its_worker_starts() {
    let n = 2001;
    let mut vars = String::new();
    for i in 0..n {
        vars += &format!(
            r#"<ScalarVariable name="x{i}" valueReference="{i}"><Real/></ScalarVariable><ScalarVariable name="der(x{i})" valueReference="{}"><Real derivative="{}"/></ScalarVariable>"#,
            n + i,
            2 * i + 1
        );
    }
    let ders: String = (0..n)
        .map(|i| format!(r#"<Unknown index="{}"/>"#, 2 * i + 2))
        .collect();
    let text = format!(
        r#"<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="m" guid="g"><ModelExchange modelIdentifier="m"/><ModelVariables>{vars}</ModelVariables><ModelStructure><Derivatives>{ders}</Derivatives></ModelStructure></fmiModelDescription>"#
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = dir.path().join("big.fmu");
    sei_fmu_testkit::pack_raw(
        &fmu,
        &[
            ("modelDescription.xml", text.as_bytes()),
            ("binaries/linux64/m.so", b"never loaded"),
        ],
    );
    // No worker program exists: the refusal comes first.
    let worker = sei_fmi::Worker::program("/nonexistent/sei-fmu-worker".into());
    let Err(e) = sei_fmi::port::linear_port(
        &fmu,
        &sei_fmi::port::PortRequest::default(),
        &worker,
        sei_fmi::Options::default(),
    ) else {
        panic!("refused")
    };
    let msg = e.to_string();
    assert!(
        msg.contains("declares 2001 continuous states, above the limit of 2000"),
        "{msg}"
    );
    assert_eq!(e.exit() as i32, 6);
    let ok = sei_fmi::Options {
        max_states: 2001,
        ..sei_fmi::Options::default()
    };
    let Err(e) = sei_fmi::port::linear_port(&fmu, &Default::default(), &worker, ok) else {
        panic!("no worker")
    };
    assert!(!e.to_string().contains("above the limit"), "{e}");
}

//! `modelDescription.xml` of FMI 2.0 and 3.0: what an importer needs of it (interfaces,
//! variables with their value references, types, causalities and starts, array dimensions,
//! the continuous states and their derivatives, outputs and event indicators).
//!
//! Parsing is strict where a mistake would silently change what is run: names are unique,
//! value references parse, a derivative points at a variable that exists, a declared array
//! dimension resolves.

use crate::error::{FmiError, Result};
use roxmltree::Node;
use std::collections::HashMap;
use std::path::Path;

/// Most elements of one array variable this importer takes.
pub const MAX_ELEMENTS: u64 = 1_000_000;

/// The FMI version of a model description.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Version {
    /// FMI 2.0.
    Fmi2,
    /// FMI 3.0.
    Fmi3,
}

/// The two FMI interfaces this importer runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Interface {
    /// Model exchange: the importer integrates the FMU's derivatives.
    ModelExchange,
    /// Co-simulation: the FMU integrates itself over each communication step.
    CoSimulation,
}

impl Interface {
    /// The element name in `modelDescription.xml`.
    pub fn element(self) -> &'static str {
        match self {
            Interface::ModelExchange => "ModelExchange",
            Interface::CoSimulation => "CoSimulation",
        }
    }
}

/// One interface element (`<ModelExchange>` or `<CoSimulation>`).
#[derive(Clone, Debug)]
pub struct InterfaceInfo {
    /// The shared library's base name.
    pub model_identifier: String,
    /// `providesDirectionalDerivative` (2.0) / `providesDirectionalDerivatives` (3.0).
    pub provides_directional_derivatives: bool,
    /// `canHandleVariableCommunicationStepSize` (co-simulation).
    pub can_handle_variable_step: bool,
    /// `needsExecutionTool`: the FMU needs another program to run; refused.
    pub needs_execution_tool: bool,
}

/// A variable's type, reduced to what the importer reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Type {
    /// Real (2.0), Float64 or Float32 (3.0).
    Real,
    /// Integer (2.0), Int8…Int64, UInt8…UInt64, Enumeration.
    Integer,
    /// Boolean.
    Boolean,
    /// Strings, binaries, clocks: declared, never read or written by this importer.
    Other,
}

/// One array dimension of an FMI 3.0 variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dimension {
    /// A fixed extent.
    Fixed(u64),
    /// The extent is the value of the (structural) parameter with this value reference.
    Variable(u32),
}

/// A model variable.
#[derive(Clone, Debug)]
pub struct Variable {
    /// Its unique name.
    pub name: String,
    /// Its value reference.
    pub vr: u32,
    /// Its type.
    pub ty: Type,
    /// The FMI 3.0 element name (`Float64`, `UInt64`, …) or the FMI 2.0 type element.
    pub type_name: String,
    /// `causality` (defaults applied: `local`).
    pub causality: String,
    /// `variability` (defaults applied: `continuous` for reals, else `discrete`).
    pub variability: String,
    /// `start`, as written (space-separated for arrays).
    pub start: Option<String>,
    /// The value reference of the variable this one is the derivative of.
    pub derivative_of: Option<u32>,
    /// Array dimensions (empty for a scalar).
    pub dimensions: Vec<Dimension>,
}

/// `<DefaultExperiment>`.
#[derive(Clone, Copy, Debug, Default)]
pub struct DefaultExperiment {
    /// `startTime`.
    pub start: Option<f64>,
    /// `stopTime`.
    pub stop: Option<f64>,
    /// `stepSize`.
    pub step: Option<f64>,
    /// `tolerance`.
    pub tolerance: Option<f64>,
}

/// What this importer knows of a model description.
#[derive(Clone, Debug)]
pub struct Description {
    /// FMI version.
    pub version: Version,
    /// `modelName`.
    pub model_name: String,
    /// `guid` (2.0) or `instantiationToken` (3.0).
    pub token: String,
    /// `<ModelExchange>`, if declared.
    pub model_exchange: Option<InterfaceInfo>,
    /// `<CoSimulation>`, if declared.
    pub co_simulation: Option<InterfaceInfo>,
    /// The variables, in file order.
    pub variables: Vec<Variable>,
    /// Value references of the continuous-state derivatives, in `<ModelStructure>` order.
    pub derivatives: Vec<u32>,
    /// Value references of the outputs, in `<ModelStructure>` order.
    pub outputs: Vec<u32>,
    /// Number of event indicators (2.0 attribute; 3.0 `<EventIndicator>` elements).
    pub event_indicators: usize,
    /// `<DefaultExperiment>`.
    pub default_experiment: DefaultExperiment,
    /// The variables by name and by (value reference, type): lookups in constant time
    /// (a description of 80 000 states is looked up once a state).
    index: Index,
}

#[derive(Clone, Debug, Default)]
struct Index {
    by_name: HashMap<String, usize>,
    by_vr: HashMap<(u32, Type), Vec<usize>>,
}

impl Index {
    fn of(variables: &[Variable]) -> Index {
        let mut ix = Index::default();
        for (i, v) in variables.iter().enumerate() {
            ix.by_name.entry(v.name.clone()).or_insert(i);
            ix.by_vr.entry((v.vr, v.ty)).or_default().push(i);
        }
        ix
    }
}

struct Ctx<'a> {
    fmu: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, field: impl Into<String>, detail: impl Into<String>) -> FmiError {
        FmiError::Description {
            fmu: self.fmu.to_path_buf(),
            field: field.into(),
            detail: detail.into(),
        }
    }
    fn attr<'n>(&self, n: Node<'n, '_>, field: &str, name: &str) -> Result<&'n str> {
        n.attribute(name)
            .ok_or_else(|| self.err(format!("{field}.{name}"), "missing"))
    }
    fn bool_attr(&self, n: Node, field: &str, name: &str) -> Result<bool> {
        match n.attribute(name) {
            None | Some("false") => Ok(false),
            Some("true") => Ok(true),
            Some(v) => Err(self.err(
                format!("{field}.{name}"),
                format!(
                    "{:?} is not a boolean (true or false)",
                    sei_io::text::line(v)
                ),
            )),
        }
    }
    fn f64_attr(&self, n: Node, field: &str, name: &str) -> Result<Option<f64>> {
        n.attribute(name)
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        self.err(
                            format!("{field}.{name}"),
                            format!("{:?} is not a finite number", sei_io::text::line(v)),
                        )
                    })
            })
            .transpose()
    }
    fn u32_attr(&self, n: Node, field: &str, name: &str) -> Result<u32> {
        let v = self.attr(n, field, name)?;
        v.trim().parse::<u32>().map_err(|_| {
            self.err(
                format!("{field}.{name}"),
                format!(
                    "{:?} is not an unsigned 32-bit integer",
                    sei_io::text::line(v)
                ),
            )
        })
    }
}

fn elements<'a, 'i>(n: Node<'a, 'i>) -> impl Iterator<Item = Node<'a, 'i>> {
    n.children().filter(|c| c.is_element())
}

fn child<'a, 'i>(n: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    elements(n).find(|c| c.has_tag_name(name))
}

/// Deepest nesting of elements accepted in `modelDescription.xml` (FMI's own structure is
/// five deep; vendor annotations add a few).
pub const MAX_DEPTH: usize = 128;

/// The byte offset at which elements nest deeper than `max`, if they do. An iterative scan
/// run before the XML parser, which recurses once per nested element (a 4 KB file of
/// 20 000 nested elements would overflow the stack): element starts count up and end tags
/// down, outside comments, CDATA sections, processing instructions and declarations;
/// quoted attribute values may hold `>`. For a well-formed prefix it counts what the
/// parser would, and the parser stops at the first ill-formed byte.
pub fn too_deep(text: &str, max: usize) -> Option<usize> {
    let b = text.as_bytes();
    let find = |from: usize, pat: &[u8]| {
        b.get(from..)
            .and_then(|t| t.windows(pat.len()).position(|w| w == pat))
            .map(|k| from + k + pat.len())
    };
    let (mut i, mut depth) = (0usize, 0usize);
    while let Some(k) = b.get(i..).and_then(|t| t.iter().position(|&c| c == b'<')) {
        let at = i + k;
        let rest = &b[at..];
        i = if rest.starts_with(b"<!--") {
            find(at + 4, b"-->")?
        } else if rest.starts_with(b"<![CDATA[") {
            find(at + 9, b"]]>")?
        } else if rest.starts_with(b"<?") {
            find(at + 2, b"?>")?
        } else if rest.starts_with(b"<!") {
            find(at + 2, b">")?
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            find(at + 2, b">")?
        } else {
            // An element start: to its `>` outside quotes.
            let mut j = at + 1;
            let mut quote = None;
            loop {
                let c = *b.get(j)?;
                match quote {
                    Some(q) if c == q => quote = None,
                    Some(_) => {}
                    None if c == b'"' || c == b'\'' => quote = Some(c),
                    None if c == b'>' => break,
                    None => {}
                }
                j += 1;
            }
            if b[j - 1] != b'/' {
                depth += 1;
                if depth > max {
                    return Some(at);
                }
            }
            j + 1
        };
    }
    None
}

/// Parse the text of `modelDescription.xml`; `fmu` names the file in errors.
pub fn parse(fmu: &Path, text: &str) -> Result<Description> {
    let cx = Ctx { fmu };
    if let Some(at) = too_deep(text, MAX_DEPTH) {
        return Err(cx.err(
            "(document)",
            format!("elements nest deeper than {MAX_DEPTH} levels (at byte {at})"),
        ));
    }
    let doc = roxmltree::Document::parse(text)
        .map_err(|e| cx.err("(document)", format!("not well-formed XML: {e}")))?;
    let root = doc.root_element();
    if !root.has_tag_name("fmiModelDescription") {
        return Err(cx.err(
            "(root)",
            format!(
                "the root element is <{}>, not <fmiModelDescription>",
                sei_io::text::line(root.tag_name().name())
            ),
        ));
    }
    let fmi_version = cx.attr(root, "fmiModelDescription", "fmiVersion")?;
    let version = if fmi_version == "2.0" {
        Version::Fmi2
    } else if fmi_version.starts_with("3.") {
        Version::Fmi3
    } else {
        return Err(cx.err(
            "fmiModelDescription.fmiVersion",
            format!(
                "{:?}: this importer runs FMI 2.0 and 3.x",
                sei_io::text::line(fmi_version)
            ),
        ));
    };
    let model_name = cx
        .attr(root, "fmiModelDescription", "modelName")?
        .to_string();
    let token = match version {
        Version::Fmi2 => cx.attr(root, "fmiModelDescription", "guid")?,
        Version::Fmi3 => cx.attr(root, "fmiModelDescription", "instantiationToken")?,
    }
    .to_string();
    let interface = |kind: Interface| -> Result<Option<InterfaceInfo>> {
        let Some(n) = child(root, kind.element()) else {
            return Ok(None);
        };
        let f = kind.element();
        let dd = match version {
            Version::Fmi2 => "providesDirectionalDerivative",
            Version::Fmi3 => "providesDirectionalDerivatives",
        };
        let id = cx.attr(n, f, "modelIdentifier")?;
        // FMI: a C identifier. It names the library's file, so nothing else may pass.
        let c_ident = id
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && id.len() <= 200;
        if !c_ident {
            return Err(cx.err(
                format!("{f}.modelIdentifier"),
                format!("{:?} is not a C identifier", sei_io::text::line(id)),
            ));
        }
        Ok(Some(InterfaceInfo {
            model_identifier: id.to_string(),
            provides_directional_derivatives: cx.bool_attr(n, f, dd)?,
            can_handle_variable_step: cx.bool_attr(
                n,
                f,
                "canHandleVariableCommunicationStepSize",
            )?,
            needs_execution_tool: cx.bool_attr(n, f, "needsExecutionTool")?,
        }))
    };
    let model_exchange = interface(Interface::ModelExchange)?;
    let co_simulation = interface(Interface::CoSimulation)?;
    if model_exchange.is_none() && co_simulation.is_none() {
        return Err(cx.err(
            "fmiModelDescription",
            "declares neither <ModelExchange> nor <CoSimulation>",
        ));
    }
    let default_experiment = match child(root, "DefaultExperiment") {
        None => DefaultExperiment::default(),
        Some(n) => DefaultExperiment {
            start: cx.f64_attr(n, "DefaultExperiment", "startTime")?,
            stop: cx.f64_attr(n, "DefaultExperiment", "stopTime")?,
            step: cx.f64_attr(n, "DefaultExperiment", "stepSize")?,
            tolerance: cx.f64_attr(n, "DefaultExperiment", "tolerance")?,
        },
    };
    let mv = child(root, "ModelVariables").ok_or_else(|| cx.err("ModelVariables", "missing"))?;
    let variables = match version {
        Version::Fmi2 => variables_2(&cx, mv)?,
        Version::Fmi3 => variables_3(&cx, mv)?,
    };
    let mut names = HashMap::new();
    for (i, v) in variables.iter().enumerate() {
        if names.insert(v.name.as_str(), i).is_some() {
            return Err(cx.err(
                format!("ModelVariables[{i}].name"),
                format!("{:?} is declared twice", sei_io::text::line(&v.name)),
            ));
        }
    }
    let ms = child(root, "ModelStructure");
    let (derivatives, outputs, event_indicators) = match (version, ms) {
        (_, None) => (Vec::new(), Vec::new(), 0),
        (Version::Fmi2, Some(ms)) => {
            let unknowns = |group: &str| -> Result<Vec<u32>> {
                let Some(g) = child(ms, group) else {
                    return Ok(Vec::new());
                };
                elements(g)
                    .filter(|u| u.has_tag_name("Unknown"))
                    .map(|u| {
                        let f = format!("ModelStructure.{group}.Unknown");
                        let index = cx.u32_attr(u, &f, "index")? as usize;
                        index
                            .checked_sub(1)
                            .and_then(|i| variables.get(i))
                            .map(|v| v.vr)
                            .ok_or_else(|| {
                                cx.err(
                                    format!("{f}.index"),
                                    format!(
                                        "{index} is not the index of a variable (1..={})",
                                        variables.len()
                                    ),
                                )
                            })
                    })
                    .collect()
            };
            let n_ei = match root.attribute("numberOfEventIndicators") {
                None => 0,
                Some(s) => s.trim().parse::<usize>().map_err(|_| {
                    cx.err(
                        "fmiModelDescription.numberOfEventIndicators",
                        "not a non-negative integer",
                    )
                })?,
            };
            (unknowns("Derivatives")?, unknowns("Outputs")?, n_ei)
        }
        (Version::Fmi3, Some(ms)) => {
            let refs = |tag: &str| -> Result<Vec<u32>> {
                elements(ms)
                    .filter(|u| u.has_tag_name(tag))
                    .map(|u| cx.u32_attr(u, &format!("ModelStructure.{tag}"), "valueReference"))
                    .collect()
            };
            let ei = refs("EventIndicator")?.len();
            (refs("ContinuousStateDerivative")?, refs("Output")?, ei)
        }
    };
    let index = Index::of(&variables);
    let d = Description {
        version,
        model_name,
        token,
        model_exchange,
        co_simulation,
        variables,
        derivatives,
        outputs,
        event_indicators,
        default_experiment,
        index,
    };
    for (k, vr) in d.derivatives.iter().enumerate() {
        let v = d.derivative(*vr).ok_or_else(|| {
            cx.err(
                format!("ModelStructure derivative {k}"),
                format!("value reference {vr} is not a real variable"),
            )
        })?;
        let state = v.derivative_of.ok_or_else(|| {
            cx.err(
                format!(
                    "ModelVariables {:?}.derivative",
                    sei_io::text::line(&v.name)
                ),
                "a listed state derivative does not say which state it is the derivative of",
            )
        })?;
        if d.by_vr(state, Type::Real).is_none() {
            return Err(cx.err(
                format!(
                    "ModelVariables {:?}.derivative",
                    sei_io::text::line(&v.name)
                ),
                format!("points at {state}, not a real variable"),
            ));
        }
    }
    for v in &d.variables {
        for dim in &v.dimensions {
            if let Dimension::Variable(r) = dim {
                if d.by_vr(*r, Type::Integer).is_none() {
                    return Err(cx.err(
                        format!("ModelVariables {:?}.Dimension", sei_io::text::line(&v.name)),
                        format!("value reference {r} is not an integer variable"),
                    ));
                }
            }
        }
    }
    Ok(d)
}

fn causality_default(c: Option<&str>) -> String {
    c.unwrap_or("local").to_string()
}

fn variables_2(cx: &Ctx, mv: Node) -> Result<Vec<Variable>> {
    let svs: Vec<Node> = elements(mv)
        .filter(|n| n.has_tag_name("ScalarVariable"))
        .collect();
    let mut out = Vec::with_capacity(svs.len());
    // A derivative attribute holds a 1-based index; resolve after all are read.
    let mut derivative_index = Vec::with_capacity(svs.len());
    for (i, sv) in svs.iter().enumerate() {
        let f = format!("ModelVariables[{i}]");
        let name = cx.attr(*sv, &f, "name")?.to_string();
        let vr = cx.u32_attr(*sv, &f, "valueReference")?;
        let te = elements(*sv)
            .next()
            .ok_or_else(|| cx.err(format!("{f}.(type)"), "no type element (Real, Integer, …)"))?;
        let type_name = te.tag_name().name().to_string();
        let ty = match type_name.as_str() {
            "Real" => Type::Real,
            "Integer" | "Enumeration" => Type::Integer,
            "Boolean" => Type::Boolean,
            _ => Type::Other,
        };
        let variability = sv
            .attribute("variability")
            .map(str::to_string)
            .unwrap_or_else(|| {
                if ty == Type::Real {
                    "continuous"
                } else {
                    "discrete"
                }
                .into()
            });
        derivative_index.push(match te.attribute("derivative") {
            None => None,
            Some(s) => Some(
                s.trim()
                    .parse::<usize>()
                    .map_err(|_| cx.err(format!("{f}.Real.derivative"), "not a variable index"))?,
            ),
        });
        out.push(Variable {
            name,
            vr,
            ty,
            type_name,
            causality: causality_default(sv.attribute("causality")),
            variability,
            start: te.attribute("start").map(str::to_string),
            derivative_of: None,
            dimensions: Vec::new(),
        });
    }
    for i in 0..out.len() {
        if let Some(k) = derivative_index[i] {
            let state = k
                .checked_sub(1)
                .and_then(|j| out.get(j))
                .map(|v| v.vr)
                .ok_or_else(|| {
                    cx.err(
                        format!("ModelVariables[{i}].Real.derivative"),
                        format!("{k} is not the index of a variable (1..={})", out.len()),
                    )
                })?;
            out[i].derivative_of = Some(state);
        }
    }
    Ok(out)
}

fn variables_3(cx: &Ctx, mv: Node) -> Result<Vec<Variable>> {
    let mut out = Vec::new();
    for (i, n) in elements(mv).enumerate() {
        let f = format!("ModelVariables[{i}]");
        let type_name = n.tag_name().name().to_string();
        let ty = match type_name.as_str() {
            "Float64" | "Float32" => Type::Real,
            "Int8" | "UInt8" | "Int16" | "UInt16" | "Int32" | "UInt32" | "Int64" | "UInt64"
            | "Enumeration" => Type::Integer,
            "Boolean" => Type::Boolean,
            _ => Type::Other,
        };
        let mut dimensions = Vec::new();
        for (k, d) in elements(n)
            .filter(|c| c.has_tag_name("Dimension"))
            .enumerate()
        {
            let df = format!("{f}.Dimension[{k}]");
            dimensions.push(
                match (d.attribute("start"), d.attribute("valueReference")) {
                    (Some(s), None) => Dimension::Fixed(s.trim().parse::<u64>().map_err(|_| {
                        cx.err(format!("{df}.start"), "not a non-negative integer")
                    })?),
                    (None, Some(_)) => {
                        Dimension::Variable(cx.u32_attr(d, &df, "valueReference")?)
                    }
                    _ => return Err(cx.err(df, "needs exactly one of start and valueReference")),
                },
            );
        }
        let derivative_of = match n.attribute("derivative") {
            None => None,
            Some(_) => Some(cx.u32_attr(n, &f, "derivative")?),
        };
        out.push(Variable {
            name: cx.attr(n, &f, "name")?.to_string(),
            vr: cx.u32_attr(n, &f, "valueReference")?,
            ty,
            type_name,
            causality: causality_default(n.attribute("causality")),
            variability: n
                .attribute("variability")
                .map(str::to_string)
                .unwrap_or_else(|| {
                    if ty == Type::Real {
                        "continuous"
                    } else {
                        "discrete"
                    }
                    .into()
                }),
            start: n.attribute("start").map(str::to_string),
            derivative_of,
            dimensions,
        });
    }
    Ok(out)
}

impl Description {
    /// The variable of this name.
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.index
            .by_name
            .get(name)
            .and_then(|&i| self.variables.get(i))
    }

    /// The variables of this value reference and type, in file order (2.0 aliases share
    /// one reference).
    fn of_vr(&self, vr: u32, ty: Type) -> impl Iterator<Item = &Variable> + Clone {
        self.index
            .by_vr
            .get(&(vr, ty))
            .into_iter()
            .flatten()
            .filter_map(|&i| self.variables.get(i))
    }

    /// The first variable of this value reference and type (2.0 aliases share one).
    pub fn by_vr(&self, vr: u32, ty: Type) -> Option<&Variable> {
        self.of_vr(vr, ty).next()
    }

    /// The state-derivative variable of value reference `vr`: among the real variables of
    /// that reference (FMI 2.0 aliases share one), the one that says which state it is the
    /// derivative of, else the first.
    pub fn derivative(&self, vr: u32) -> Option<&Variable> {
        let mut of_vr = self.of_vr(vr, Type::Real);
        let first = of_vr.clone().next();
        of_vr.find(|v| v.derivative_of.is_some()).or(first)
    }

    /// The interface element of `kind`, if declared.
    pub fn interface(&self, kind: Interface) -> Option<&InterfaceInfo> {
        match kind {
            Interface::ModelExchange => self.model_exchange.as_ref(),
            Interface::CoSimulation => self.co_simulation.as_ref(),
        }
    }

    /// The number of elements of `v`, resolving variable dimensions through `extent`
    /// (the current value of a structural parameter, by value reference).
    pub fn size_of(&self, v: &Variable, extent: &dyn Fn(u32) -> Option<u64>) -> Option<usize> {
        let mut n: u64 = 1;
        for d in &v.dimensions {
            let k = match d {
                Dimension::Fixed(k) => *k,
                Dimension::Variable(r) => extent(*r)?,
            };
            n = n.checked_mul(k)?;
        }
        // Larger arrays are refused: every element may become a name or a value here.
        (n <= MAX_ELEMENTS)
            .then_some(n)
            .and_then(|n| usize::try_from(n).ok())
    }

    /// The platform directory of the binaries this importer can load here
    /// (`binaries/<platform>/`), by FMI version.
    pub fn platform(&self) -> &'static str {
        platform_dir(self.version)
    }
}

/// The platform directory name for this machine (`linux64` in 2.0, `x86_64-linux` in 3.0).
pub fn platform_dir(version: Version) -> &'static str {
    match (version, std::env::consts::ARCH, std::env::consts::OS) {
        (Version::Fmi2, "x86_64", "linux") => "linux64",
        (Version::Fmi2, "x86_64", "macos") => "darwin64",
        (Version::Fmi2, "x86_64", "windows") => "win64",
        (Version::Fmi3, "x86_64", "linux") => "x86_64-linux",
        (Version::Fmi3, "aarch64", "linux") => "aarch64-linux",
        (Version::Fmi3, "x86_64", "macos") => "x86_64-darwin",
        (Version::Fmi3, "aarch64", "macos") => "aarch64-darwin",
        (Version::Fmi3, "x86_64", "windows") => "x86_64-windows",
        _ => "unsupported-platform",
    }
}

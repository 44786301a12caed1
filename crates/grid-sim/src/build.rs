//! From a scenario file to a [`System`]: every field validated, refused with its path
//! named (`buses[1].load.r: must be a finite positive number`), referenced files read
//! (parameter files with overrides, design files), events resolved, and the stage checks
//! (every bus has a path to the neutral, every island a grid-forming IBR).

use crate::model::{
    Action, Bus, CplFilter, Event, Ibr, IbrModel, Inverter, Line, Load, Noise, Sei, System,
    DEFAULT_V_DC,
};
use crate::scenario::{resolve, Fidelity, LoadSpec, Scenario};
use std::path::Path;

/// Reads a file a scenario names: a regular file of at most 256 MiB of UTF-8 text.
fn read_file(p: &Path) -> std::io::Result<String> {
    sei_io::output::read_text(p, sei_io::output::MAX_INPUT_BYTES).map_err(std::io::Error::other)
}

/// Most events a scenario may hold.
pub const MAX_EVENTS: usize = 10_000;

/// Highest sampling rate of an SEI's sensor noise (Hz).
pub const MAX_NOISE_RATE_HZ: f64 = 1e6;

/// Longest name of an inverter, bus or line.
pub const MAX_NAME: usize = 64;

/// Refuses a name that could not be a file-name stem or a CSV column: empty, too long,
/// starting with '.', holding a path separator, a ':' or a control or text-direction
/// character (figures are named after inverters).
fn check_name(field: String, name: &str) -> crate::Result<()> {
    let ok = !name.is_empty()
        && name != "all"
        && name.chars().count() <= MAX_NAME
        && !name.starts_with('.')
        && !name.contains(['/', '\\', ':'])
        && sei_io::text::safe(name) == name;
    if ok {
        Ok(())
    } else {
        Err(bad(
            field,
            format!(
                "\"{}\" is not a name: 1 to {MAX_NAME} printable characters, no '/', '\\', ':', not starting with '.', not \"all\" (the figures of all inverters)",
                sei_io::text::safe(name)
            ),
        ))
    }
}

fn bad(field: String, detail: impl Into<String>) -> crate::Error {
    crate::Error::Input(format!("{field}: {}", detail.into()))
}

/// Refuses `name` at `list[i].name` if an earlier entry has it.
fn unique<'a>(
    mut earlier: impl Iterator<Item = &'a str>,
    list: &str,
    i: usize,
    what: &str,
    name: &str,
) -> crate::Result<()> {
    check_name(format!("{list}[{i}].name"), name)?;
    if earlier.any(|x| x == name) {
        return Err(bad(
            format!("{list}[{i}].name"),
            format!("duplicate {what} \"{name}\""),
        ));
    }
    Ok(())
}

fn pos(field: String, x: f64) -> crate::Result<()> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(bad(
            field,
            format!("must be a finite positive number, got {x}"),
        ))
    }
}

/// Validates a load (`field` names it) into a [`Load`] and, for a constant-power load, its
/// measurement filter.
fn load_from(field: &str, l: &LoadSpec) -> crate::Result<(Load, Option<CplFilter>)> {
    let cpl_only = l.q.is_some() || l.v_min.is_some() || l.tau.is_some();
    match (l.r, l.p) {
        (Some(r), None) => {
            pos(format!("{field}.r"), r)?;
            if cpl_only {
                return Err(bad(
                    field.into(),
                    "q, v_min and tau belong to a constant-power load (p)",
                ));
            }
            match l.l {
                None => Ok((Load { g: 1.0 / r, ..Load::NONE }, None)),
                Some(ind) => {
                    pos(format!("{field}.l"), ind)?;
                    Ok((
                        Load {
                            rl: Some((r, ind)),
                            ..Load::NONE
                        },
                        None,
                    ))
                }
            }
        }
        (None, Some(pw)) => {
            pos(format!("{field}.p"), pw)?;
            if l.l.is_some() {
                return Err(bad(
                    format!("{field}.l"),
                    "l belongs to a constant-impedance load (r)",
                ));
            }
            let q = l.q.unwrap_or(0.0);
            if !q.is_finite() {
                return Err(bad(format!("{field}.q"), "must be finite"));
            }
            let v_min = l.v_min.unwrap_or(0.7 * 220.0 * 2f64.sqrt());
            pos(format!("{field}.v_min"), v_min)?;
            let tau = l.tau.unwrap_or(0.02);
            pos(format!("{field}.tau"), tau)?;
            Ok((
                Load {
                    p: pw,
                    q,
                    ..Load::NONE
                },
                Some(CplFilter { v_min, tau }),
            ))
        }
        (None, None) if !cpl_only && l.l.is_none() => Ok((Load::NONE, None)),
        _ => Err(bad(
            field.into(),
            "give exactly one of \"r\" (constant impedance, with \"l\" for R + L) or \"p\" (constant power)",
        )),
    }
}

fn opt_pos(field: &str, x: Option<f64>) -> crate::Result<Option<f64>> {
    if let Some(v) = x {
        pos(field.into(), v)?;
    }
    Ok(x)
}

impl System {
    /// Validates a scenario and assembles the system; `base` resolves relative paths.
    pub fn build(sc: &Scenario, base: &Path) -> crate::Result<System> {
        Self::build_with(sc, base, &read_file)
    }

    /// As [`System::build`], reading referenced files through `read` (e.g. embedded copies).
    pub fn build_with(
        sc: &Scenario,
        base: &Path,
        read: &dyn Fn(&Path) -> std::io::Result<String>,
    ) -> crate::Result<System> {
        Self::assemble(sc, base, read)
    }

    /// [`System::build_with`]; every refusal names its field.
    fn assemble(
        sc: &Scenario,
        base: &Path,
        read: &dyn Fn(&Path) -> std::io::Result<String>,
    ) -> crate::Result<System> {
        check_globals(sc)?;
        let sim = &sc.simulation;
        let fidelity = sim.model;
        let mut buses = buses_of(sc)?;
        let ibrs = ibrs_of(sc, &buses, fidelity, base, read)?;
        let lines = lines_of(sc, &buses)?;
        let events = events_of(sc, &mut buses, &lines, &ibrs)?;
        let mut offsets = Vec::new();
        let mut n_ibr_states = 0;
        for ibr in &ibrs {
            offsets.push(n_ibr_states);
            n_ibr_states += ibr.model.n_states(fidelity);
        }
        if let Some(n) = &sc.name {
            if sei_io::text::safe(n) != n.as_str() || n.chars().count() > 200 {
                return Err(bad(
                    "name".into(),
                    "must be printable text (no control or text-direction characters, no backslash), at most 200 characters",
                ));
            }
        }
        let mut sys = System {
            name: sc.name.clone().unwrap_or_default(),
            omega_0: sc.omega_0,
            fidelity,
            buses,
            ibrs,
            lines,
            events,
            t_end: sim.t_end,
            energy_windows: Vec::new(),
            rtol: opt_pos("simulation.rtol", sim.rtol)?,
            atol: opt_pos("simulation.atol", sim.atol)?,
            output_step: opt_pos("simulation.output_step", sim.output_step)?,
            record: None,
            zoom: None,
            warm_up: crate::emt::DEFAULT_WARM_UP,
            start_flat: match sim.start.as_deref() {
                None | Some("equilibrium") => false,
                Some("flat") => true,
                Some(other) => {
                    return Err(bad(
                        "simulation.start".into(),
                        format!(
                            "{:?}: \"equilibrium\" or \"flat\"",
                            sei_io::text::line(other)
                        ),
                    ))
                }
            },
            v_dc: opt_pos("simulation.v_dc", sim.v_dc)?.unwrap_or(DEFAULT_V_DC),
            offsets,
            n_ibr_states,
            cpl_buses: Vec::new(),
            rl_buses: Vec::new(),
        };
        sys.rl_buses = (0..sys.buses.len()).filter(|&b| sys.buses[b].rl).collect();
        sys.cpl_buses = (0..sys.buses.len())
            .filter(|&b| sys.buses[b].cpl.is_some())
            .collect();
        simulation_settings(&mut sys, sim)?;
        check_stages(&sys)?;
        Ok(sys)
    }
}

/// Reads an IBR parameter file with per-field overrides (errors name the file).
pub fn ibr_from_file(
    path: &Path,
    overrides: &serde_json::Map<String, serde_json::Value>,
) -> crate::Result<IbrModel> {
    ibr_file(path, overrides)
}

fn ibr_file(
    path: &Path,
    overrides: &serde_json::Map<String, serde_json::Value>,
) -> crate::Result<IbrModel> {
    let spec = crate::scenario::IbrSpec {
        name: String::new(),
        params: Some(path.to_path_buf()),
        fmu: None,
        set: Default::default(),
        coupling: None,
        fmu_timeout: None,
        overrides: overrides.clone(),
        bus: String::new(),
        connected: true,
        sei: None,
    };
    // A lone parameter file: its fields are named without the scenario's `ibrs[0].`.
    ibr_model(&spec, 0, Path::new("."), &read_file).map_err(|e| match e {
        crate::Error::Input(m) => crate::Error::Input(m.replacen("ibrs[0].", "", 1)),
        other => other,
    })
}

/// The inverter `ibrs[i]`: its parameter file, or its FMU started in a worker.
fn inverter(
    s: &crate::scenario::IbrSpec,
    i: usize,
    base: &Path,
    fidelity: Fidelity,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
) -> crate::Result<Inverter> {
    let Some(fmu) = &s.fmu else {
        if !s.set.is_empty() {
            return Err(bad(format!("ibrs[{i}].set"), "only an FMU inverter (\"fmu\") takes \"set\"; a parameter file takes \"overrides\""));
        }
        if s.fmu_timeout.is_some() {
            return Err(bad(
                format!("ibrs[{i}].fmu_timeout"),
                "only an FMU inverter (\"fmu\") has calls to time out",
            ));
        }
        if s.coupling.is_some() {
            return Err(bad(
                format!("ibrs[{i}].coupling"),
                "a parameter-file inverter's coupling inductor is its file's rc and lc",
            ));
        }
        return ibr_model(s, i, base, read).map(Inverter::Params);
    };
    if s.params.is_some() {
        return Err(bad(
            format!("ibrs[{i}]"),
            "give \"params\" or \"fmu\", not both",
        ));
    }
    if !s.overrides.is_empty() {
        return Err(bad(
            format!("ibrs[{i}].overrides"),
            "an FMU inverter takes \"set\" (its variables), not overrides",
        ));
    }
    if fidelity != Fidelity::Detailed {
        return Err(bad(
            format!("ibrs[{i}].fmu"),
            "an FMU inverter runs in the detailed model only (its states are the FMU's)",
        ));
    }
    let Some(c) = s.coupling else {
        return Err(bad(format!("ibrs[{i}].coupling"), "an FMU inverter needs its coupling inductor, {\"r\": Ω, \"l\": H}: the network's element, not the black box's"));
    };
    pos(format!("ibrs[{i}].coupling.r"), c.r)?;
    pos(format!("ibrs[{i}].coupling.l"), c.l)?;
    let mut set = Vec::new();
    for (name, v) in &s.set {
        let field = format!("ibrs[{i}].set.{}", sei_io::text::line(name));
        if sei_fmi::port::DQ_INPUTS
            .iter()
            .chain(&sei_fmi::port::ABC_INPUTS)
            .any(|n| n == name)
        {
            return Err(bad(field, "the port's input: the network drives it"));
        }
        let num = |v: &serde_json::Value| match v {
            serde_json::Value::Bool(b) => Some(f64::from(u8::from(*b))),
            other => other.as_f64().filter(|x| x.is_finite()),
        };
        let values = match v {
            serde_json::Value::Array(a) => a.iter().map(num).collect::<Option<Vec<f64>>>(),
            other => num(other).map(|x| vec![x]),
        }
        .ok_or_else(|| bad(field, "a finite number, a boolean or an array of numbers"))?;
        set.push((name.clone(), values));
    }
    let timeout = s.fmu_timeout.unwrap_or(crate::fmu_ibr::FMU_CALL_TIMEOUT);
    if !(timeout > 0.0 && timeout <= 3600.0) {
        return Err(bad(
            format!("ibrs[{i}].fmu_timeout"),
            "seconds in (0, 3600]",
        ));
    }
    let path = resolve(base, fmu);
    let f = crate::fmu_ibr::FmuIbr::open(&path, &set, (c.r, c.l), timeout).map_err(|e| {
        let m = format!("ibrs[{i}].fmu: {e}");
        match e.exit() {
            sei_io::Exit::Input => crate::Error::Input(m),
            _ => crate::Error::Computation(m),
        }
    })?;
    Ok(Inverter::Fmu(std::sync::Arc::new(f)))
}

fn ibr_model(
    s: &crate::scenario::IbrSpec,
    i: usize,
    base: &Path,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
) -> crate::Result<IbrModel> {
    let Some(params) = &s.params else {
        return Err(bad(
            format!("ibrs[{i}]"),
            "give the inverter's parameter file as \"params\" (or its FMU as \"fmu\")",
        ));
    };
    let path = resolve(base, params);
    let text = read(&path).map_err(|e| {
        bad(
            format!("ibrs[{i}].params"),
            format!("cannot read {}: {e}", path.display()),
        )
    })?;
    let mut v: serde_json::Value = sei_io::json::value(&text).map_err(|e| {
        bad(
            format!("ibrs[{i}].params"),
            format!("{}: {e}", path.display()),
        )
    })?;
    if let Some(obj) = v.as_object_mut() {
        for (k, val) in &s.overrides {
            if k == "kind" {
                return Err(bad(
                    format!("ibrs[{i}].overrides.kind"),
                    "the kind cannot be overridden",
                ));
            }
            obj.insert(k.clone(), val.clone());
        }
    }
    sei_ibr::ibr_from_value(v).map_err(|e| {
        bad(
            format!("ibrs[{i}].params/overrides"),
            format!("{} ({})", e, path.display()),
        )
    })
}

fn sei_from(
    z: &crate::scenario::SeiSpec,
    base: &Path,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
    field: &str,
    t_end: f64,
) -> crate::Result<Sei> {
    let (alpha, beta, kappa) = match (&z.design, z.alpha, z.beta, z.kappa) {
        (Some(d), None, None, None) => {
            let path = resolve(base, d);
            let text = read(&path).map_err(|e| {
                bad(
                    format!("{field}.design"),
                    format!("cannot read {}: {e}", path.display()),
                )
            })?;
            let df = sei_design::design_file::DesignFile::parse(&text).map_err(|e| {
                bad(
                    format!("{field}.design"),
                    format!("{}: {e}", path.display()),
                )
            })?;
            (df.alpha, df.beta, df.kappa)
        }
        (None, Some(a), Some(b), Some(k)) => (a, b, k),
        _ => return Err(bad(
            field.into(),
            "give either \"design\" (a sei-design file) or all of \"alpha\", \"beta\", \"kappa\"",
        )),
    };
    for (f, v) in [("alpha", alpha), ("beta", beta), ("kappa", kappa)] {
        if !(v.is_finite() && (v == 0.0 || (1e-100..=1e100).contains(&v.abs()))) {
            return Err(bad(
                format!("{field}.{f}"),
                format!("{v:e} must be 0 or of magnitude in [1e-100, 1e100]"),
            ));
        }
    }
    if !(z.armed_at.is_finite() && z.armed_at >= 0.0 && z.armed_at <= t_end) {
        return Err(bad(
            format!("{field}.armed_at"),
            format!("must be within [0, t_end = {t_end}]"),
        ));
    }
    let noise = match &z.noise {
        None => None,
        Some(n) => {
            if !n.snr_db.is_finite() {
                return Err(bad(format!("{field}.noise.snr_db"), "must be finite"));
            }
            pos(format!("{field}.noise.rate_hz"), n.rate_hz)?;
            if n.rate_hz > MAX_NOISE_RATE_HZ {
                return Err(bad(
                    format!("{field}.noise.rate_hz"),
                    format!("{} Hz is above the {MAX_NOISE_RATE_HZ} Hz a sensor of this model may sample at", n.rate_hz),
                ));
            }
            Some(Noise {
                snr_db: n.snr_db,
                seed: n.seed,
                rate_hz: n.rate_hz,
            })
        }
    };
    Ok(Sei {
        alpha,
        beta,
        kappa,
        armed_at: z.armed_at,
        noise,
    })
}

/// `omega_0` and `simulation.t_end`, checked.
fn check_globals(sc: &Scenario) -> crate::Result<()> {
    pos("omega_0".into(), sc.omega_0)?;
    if !(1.0..=1e5).contains(&sc.omega_0) {
        return Err(bad(
            "omega_0".into(),
            format!(
                "{:e} rad/s is outside [1, 1e5] rad/s (a power system's frequency)",
                sc.omega_0
            ),
        ));
    }
    let sim = &sc.simulation;
    pos("simulation.t_end".into(), sim.t_end)?;
    if sim.t_end < 1e-6 {
        return Err(bad(
            "simulation.t_end".into(),
            format!(
                "{:e} s is shorter than 1 µs, less than one step of any mode",
                sim.t_end
            ),
        ));
    }
    Ok(())
}

/// The buses, their loads and neutral resistances (`buses[i]`).
fn buses_of(sc: &Scenario) -> crate::Result<Vec<Bus>> {
    let mut buses: Vec<Bus> = Vec::new();
    for (i, b) in sc.buses.iter().enumerate() {
        unique(
            buses.iter().map(|x| x.name.as_str()),
            "buses",
            i,
            "bus",
            &b.name,
        )?;
        let (load0, cpl) = match &b.load {
            Some(l) if l.bus.is_some() => {
                return Err(bad(
                    format!("buses[{i}].load.bus"),
                    "a bus's own load names no bus (only a load step does)",
                ))
            }
            Some(l) => load_from(&format!("buses[{i}].load"), l)?,
            None => (Load::NONE, None),
        };
        let g_n = match b.r_n {
            Some(rn) => {
                pos(format!("buses[{i}].r_n"), rn)?;
                1.0 / rn
            }
            None => 0.0,
        };
        buses.push(Bus {
            name: b.name.clone(),
            g_n,
            load0,
            cpl,
            rl: load0.rl.is_some(),
        });
    }
    Ok(buses)
}

/// The index of the bus called `name`, or an error at `field`.
fn bus_of(buses: &[Bus], field: String, name: &str) -> crate::Result<usize> {
    buses
        .iter()
        .position(|b| b.name == name)
        .ok_or_else(|| bad(field, format!("bus \"{name}\" does not exist")))
}

/// The inverters, their models and SEIs (`ibrs[i]`).
fn ibrs_of(
    sc: &Scenario,
    buses: &[Bus],
    fidelity: Fidelity,
    base: &Path,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
) -> crate::Result<Vec<Ibr>> {
    let sim = &sc.simulation;
    let mut ibrs: Vec<Ibr> = Vec::new();
    for (i, s) in sc.ibrs.iter().enumerate() {
        unique(
            ibrs.iter().map(|x| x.name.as_str()),
            "ibrs",
            i,
            "IBR",
            &s.name,
        )?;
        let inv = inverter(s, i, base, fidelity, read)?;
        if let (Inverter::Params(IbrModel::Gfl(_)), Fidelity::Droop) = (&inv, fidelity) {
            return Err(bad(
                format!("ibrs[{i}].params"),
                "the droop-only model (simulation.model = \"droop\") covers grid-forming IBRs only",
            ));
        }
        if let (Inverter::Params(IbrModel::Gfm(g)), Fidelity::Droop) = (&inv, fidelity) {
            if g.power_control == sei_ibr::params::PowerControl::Angle {
                return Err(bad(
                    format!("ibrs[{i}].params"),
                    "the droop-only model (simulation.model = \"droop\") has the frequency droop only; use the detailed model for an angle droop",
                ));
            }
        }
        if let (Inverter::Params(IbrModel::Gfl(_)), false) = (&inv, s.connected) {
            return Err(bad(
                format!("ibrs[{i}].connected"),
                "a grid-following IBR cannot run without a grid to follow; start it connected",
            ));
        }
        let sei = match &s.sei {
            None => None,
            Some(_) if fidelity == Fidelity::Droop => {
                return Err(bad(
                    format!("ibrs[{i}].sei"),
                    "an SEI acts in the EMT time scale, which the droop-only model leaves out",
                ))
            }
            Some(z) => Some(sei_from(
                z,
                base,
                read,
                &format!("ibrs[{i}].sei"),
                sim.t_end,
            )?),
        };
        ibrs.push(Ibr {
            name: s.name.clone(),
            model: inv,
            bus: bus_of(buses, format!("ibrs[{i}].bus"), &s.bus)?,
            connected0: s.connected,
            sei,
        });
    }
    if ibrs.is_empty() {
        return Err(bad("ibrs".into(), "a scenario needs at least one IBR"));
    }
    Ok(ibrs)
}

/// The lines (`lines[i]`).
fn lines_of(sc: &Scenario, buses: &[Bus]) -> crate::Result<Vec<Line>> {
    let mut lines: Vec<Line> = Vec::new();
    for (i, l) in sc.lines.iter().enumerate() {
        unique(
            lines.iter().map(|x| x.name.as_str()),
            "lines",
            i,
            "line",
            &l.name,
        )?;
        let from = bus_of(buses, format!("lines[{i}].from"), &l.from)?;
        let to = bus_of(buses, format!("lines[{i}].to"), &l.to)?;
        if from == to {
            return Err(bad(format!("lines[{i}]"), "from and to are the same bus"));
        }
        pos(format!("lines[{i}].r"), l.r)?;
        pos(format!("lines[{i}].l"), l.l)?;
        lines.push(Line {
            name: l.name.clone(),
            from,
            to,
            r: l.r,
            l: l.l,
            closed0: l.closed,
        });
    }
    Ok(lines)
}

/// The events (`events[i]`), sorted by time; a load step may give its bus a constant-power
/// filter or an R + L branch, so the buses are updated.
fn events_of(
    sc: &Scenario,
    buses: &mut [Bus],
    lines: &[Line],
    ibrs: &[Ibr],
) -> crate::Result<Vec<Event>> {
    let sim = &sc.simulation;
    if sc.events.len() > MAX_EVENTS {
        return Err(bad(
            "events".into(),
            format!(
                "{} events, above the limit of {MAX_EVENTS} a scenario may hold",
                sc.events.len()
            ),
        ));
    }
    let mut events: Vec<Event> = Vec::new();
    for (i, e) in sc.events.iter().enumerate() {
        let field = format!("events[{i}]");
        if !(e.t.is_finite() && e.t >= 0.0) {
            return Err(bad(format!("{field}.t"), "must be a finite time >= 0"));
        }
        if e.t > sim.t_end {
            return Err(bad(
                format!("{field}.t"),
                format!("{} is after simulation.t_end = {}", e.t, sim.t_end),
            ));
        }
        let given = [
            e.close.is_some(),
            e.open.is_some(),
            e.load.is_some(),
            e.connect.is_some(),
            e.disconnect.is_some(),
        ];
        if given.iter().filter(|g| **g).count() != 1 {
            return Err(bad(
                field,
                "give exactly one of \"close\", \"open\" (a line), \"load\" (a load step), \"connect\", \"disconnect\" (an IBR)",
            ));
        }
        let action = action_of(&field, e, buses, lines, ibrs)?;
        // Two events at one instant on one line, IBR or bus would race: which one
        // wins would depend on the order in the file.
        let target = |a: &Action| match a {
            Action::Line { line, .. } => (0, *line),
            Action::Ibr { ibr, .. } => (1, *ibr),
            Action::Load { bus, .. } => (2, *bus),
        };
        if let Some(j) = events
            .iter()
            .position(|o| o.t == e.t && target(&o.action) == target(&action))
        {
            return Err(bad(
                format!("{field}.t"),
                format!(
                    "events[{j}] acts on the same {} at the same instant t = {}; give them different times",
                    ["line", "IBR", "bus load"][target(&action).0],
                    e.t
                ),
            ));
        }
        events.push(Event { t: e.t, action });
    }
    events.sort_by(|a, b| a.t.total_cmp(&b.t));
    Ok(events)
}

/// The simulation settings that need the assembled system: energy windows, zoom centres,
/// recorded columns.
fn simulation_settings(sys: &mut System, sim: &crate::scenario::SimSpec) -> crate::Result<()> {
    for (i, w) in sim.energy_windows.iter().enumerate() {
        if !(w[0].is_finite()
            && w[1].is_finite()
            && 0.0 <= w[0]
            && w[0] < w[1]
            && w[1] <= sys.t_end)
        {
            return Err(bad(
                format!("simulation.energy_windows[{i}]"),
                "must be [t_a, t_b] with 0 <= t_a < t_b <= t_end",
            ));
        }
        sys.energy_windows.push(*w);
    }
    if let Some(z) = &sim.zoom {
        for (i, &c) in z.iter().enumerate() {
            if !(c.is_finite() && (0.0..=sys.t_end).contains(&c)) {
                return Err(bad(
                    format!("simulation.zoom[{i}]"),
                    format!("{c} is outside [0, t_end = {}]", sys.t_end),
                ));
            }
        }
        sys.zoom = Some(z.clone());
    }
    if let Some(w) = sim.warm_up {
        if !(w.is_finite() && (0.01..=60.0).contains(&w)) {
            return Err(bad(
                "simulation.warm_up".into(),
                format!("{w} s is outside [0.01, 60] s"),
            ));
        }
        sys.warm_up = w;
    }
    if let Some(rec) = &sim.record {
        let mut cols = crate::output::all_columns(sys);
        cols.extend(crate::emt::abc_columns(sys));
        for (i, r) in rec.iter().enumerate() {
            if !cols.iter().any(|c| crate::output::column_matches(r, c)) {
                return Err(bad(
                    format!("simulation.record[{i}]"),
                    format!(
                        "\"{r}\" matches no column; columns are like {}",
                        cols.iter().take(8).cloned().collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
        }
        sys.record = Some(rec.clone());
    }
    Ok(())
}

/// Every topology stage: every bus has something to the neutral, and every island a
/// connected grid-forming IBR to form its voltage.
fn check_stages(sys: &System) -> crate::Result<()> {
    // Every stage: every bus has something to the neutral, and every island a
    // connected grid-forming IBR to form its voltage.
    for (k, (t0, topo)) in sys.stages().iter().enumerate() {
        for (b, bus) in sys.buses.iter().enumerate() {
            if topo.g[b] == 0.0 && topo.p[b] == 0.0 {
                return Err(bad(
                    format!("buses[{b}]"),
                    format!("bus \"{}\" has no resistive or constant-power load and no r_n in topology stage {k} (from t = {t0}): with inductive branches only its voltage would be undefined", bus.name),
                ));
            }
        }
        for isl in sys.islands(topo) {
            let formed =
                sys.ibrs.iter().enumerate().any(|(j, x)| {
                    topo.connected[j] && isl.contains(&x.bus) && x.model.may_form_grid()
                });
            if !formed {
                let names: Vec<&str> = isl.iter().map(|&b| sys.buses[b].name.as_str()).collect();
                return Err(bad(
                    "buses".into(),
                    format!("buses {names:?} have no connected grid-forming IBR in topology stage {k} (from t = {t0}): nothing forms their voltage"),
                ));
            }
        }
    }
    Ok(())
}

/// The action of event `e` (`field` names it).
fn action_of(
    field: &str,
    e: &crate::scenario::EventSpec,
    buses: &mut [Bus],
    lines: &[Line],
    ibrs: &[Ibr],
) -> crate::Result<Action> {
    let line_of = |key: &str, name: &str| {
        lines.iter().position(|l| l.name == name).ok_or_else(|| {
            bad(
                format!("{field}.{key}"),
                format!("line \"{name}\" does not exist"),
            )
        })
    };
    let ibr_of = |key: &str, name: &str| {
        ibrs.iter().position(|x| x.name == name).ok_or_else(|| {
            bad(
                format!("{field}.{key}"),
                format!("IBR \"{name}\" does not exist"),
            )
        })
    };
    let action = if let Some(n) = &e.close {
        Action::Line {
            line: line_of("close", n)?,
            close: true,
        }
    } else if let Some(n) = &e.open {
        Action::Line {
            line: line_of("open", n)?,
            close: false,
        }
    } else if let Some(n) = &e.connect {
        Action::Ibr {
            ibr: ibr_of("connect", n)?,
            connect: true,
        }
    } else if let Some(n) = &e.disconnect {
        let k = ibr_of("disconnect", n)?;
        if matches!(ibrs[k].model, Inverter::Params(IbrModel::Gfl(_))) {
            return Err(bad(
                format!("{field}.disconnect"),
                format!("\"{n}\" is grid-following: it cannot run without a grid to follow"),
            ));
        }
        Action::Ibr {
            ibr: k,
            connect: false,
        }
    } else if let Some(ls) = &e.load {
        let bus = ls
            .bus
            .as_deref()
            .ok_or_else(|| bad(format!("{field}.load.bus"), "a load step names its bus"))?;
        let b = bus_of(buses, format!("{field}.load.bus"), bus)?;
        let (load, filter) = load_from(&format!("{field}.load"), ls)?;
        if let Some(f) = filter {
            match buses[b].cpl {
                Some(old) if old != f => {
                    return Err(bad(
                        format!("{field}.load"),
                        format!("bus \"{}\" already has a constant-power load with v_min = {}, tau = {}; a load step keeps them", bus, old.v_min, old.tau),
                    ))
                }
                _ => buses[b].cpl = Some(f),
            }
        }
        buses[b].rl |= load.rl.is_some();
        Action::Load { bus: b, load }
    } else {
        return Err(bad(field.to_string(), "no action given"));
    };
    Ok(action)
}

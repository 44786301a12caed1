//! The seed's inverters as an FMI 2.0 FMU, model exchange and co-simulation: the shared
//! library that `gain-cert export-fmu` puts in an `.fmu` after writing the inverter's
//! parameters into its slot ([`sei_ibr::embed`]).
//!
//! ## The model: one set of equations
//! The inverter block is `grid_sim::dynamics::detailed` (controllers, bridge limit, LC
//! filter), the same function the simulator runs, in the inverter's own d-q frame: the
//! frame angle δ is not a state of the FMU (it rotates the port into a common frame, which
//! is the importer's business), and the frame frequency ω_n is an output.
//!
//! With the Boolean parameter `emt_time_scale` set, the block is
//! `grid_sim::dynamics::fast_block`: the slow states (P, Q of a GFM, the PLL's η of a GFL)
//! are held at their values at initialisation and ω_n with them. That is the seed's
//! EMT-time-scale model, the one a manufacturer certifies; its linearisation is
//! `sei_ibr::linear_model` of the same parameters (checked by `gain-cert`'s tests).
//!
//! ## The port (`specs/formats/fmu-port.md`)
//! Inputs `i_od`, `i_oq`: the terminal current **into** the inverter (A); outputs `v_od`,
//! `v_oq` (V, the filter capacitor's voltage) and `omega` (rad/s). At initialisation the
//! states are set to the steady state for the inputs' values (Newton's method on the block).
//! Directional derivatives are exact (forward-mode AD of the same block).
//!
//! ## The three-phase port (`gain-cert export-fmu --port abc`)
//! Co-simulation only. Inputs `i_a`, `i_b`, `i_c` (the terminal currents into the
//! inverter, A), outputs `v_a`, `v_b`, `v_c` (V) and `omega`. The frame angle θ is then a
//! state (δ's slot, θ̇ = ω_n, θ = 0 at initialisation): the block sees i_odq = Park(θ, i_abc)
//! (amplitude-invariant, as `grid_sim::emt::park`) and shows v_abc = Park⁻¹(θ, v_odq). The
//! states stay hidden, as an EMT tool's export hides them.
//!
//! ## The audience (`gain-cert export-fmu --for`)
//! The slot says who the export is for ([`sei_ibr::fmu::Audience`]). An operator's export
//! is sealed: instantiation for model exchange is refused, and so is every call that reads
//! or sets the states, their derivatives or directional derivatives (its model description
//! declares none of them), so the operator runs the port's behaviour and nothing else. The
//! certification export answers them all.
//!
//! ## Co-simulation
//! `fmi2DoStep` integrates with the classical RK4 method, inputs held over the step (on the
//! three-phase port: i_abc held, in the stationary frame), at internal steps of at most
//! [`MAX_INTERNAL_STEP`].

#![allow(unsafe_code)]

use grid_sim::dual::{Dual, Scalar};
use grid_sim::dynamics::{
    block_steady_state, detailed, fast_block, n_control, nominal_block, terminal,
};
use grid_sim::emt::{inv_park, park};
use grid_sim::layout::filter;
use grid_sim::model::{IbrModel, DEFAULT_V_DC};
use sei_ibr::embed::{empty_slot, token, HEADER_LEN, MARKER, SLOT_LEN};
use sei_ibr::fmu::{Audience, Port};
use std::ffi::{c_char, c_int, c_void, CStr, CString};

/// Largest internal RK4 step of `fmi2DoStep` (s): 5 µs, under a tenth of the fastest time
/// constant of the seed's inverters (the current loop, about 0.1 ms).
pub const MAX_INTERNAL_STEP: f64 = 5e-6;

/// The parameter slot that `gain-cert export-fmu` fills.
#[no_mangle]
#[used]
pub static SEI_IBR_PARAMS: [u8; SLOT_LEN] = empty_slot();

/// Value references (declared in `sei_ibr::fmu`, which writes the model description).
pub mod vr {
    pub use sei_ibr::fmu::{
        VR_DER as DER, VR_EMT as EMT, VR_I_ABC as I_ABC, VR_I_OD as I_OD, VR_I_OQ as I_OQ,
        VR_OMEGA as OMEGA, VR_STATE as STATE, VR_V_ABC as V_ABC, VR_V_OD as V_OD, VR_V_OQ as V_OQ,
    };
}

/// The number of FMU states of a model: its block without δ.
pub fn n_states(model: &IbrModel) -> usize {
    n_control(model) + filter::LEN - 1
}

/// d/dt of the block (δ's entry 0) and ω_n, for states `x` (δ first) and inputs `u`.
fn rhs<S: Scalar>(model: &IbrModel, frozen: Option<f64>, x: &[S], u: [S; 2]) -> (Vec<S>, S) {
    let nc = n_control(model);
    let vo = [x[nc + filter::V_OD], x[nc + filter::V_OQ]];
    let i_out = [-u[0], -u[1]];
    let mut d = vec![S::c(0.0); x.len()];
    let omega = match frozen {
        Some(w) => {
            fast_block(model, DEFAULT_V_DC, x, i_out, w, &mut d);
            S::c(w)
        }
        None => {
            let t = terminal(None, vo, i_out);
            // With the frame frequency 0, δ's derivative is ω_n itself.
            detailed(model, DEFAULT_V_DC, x, &t, S::c(0.0), &mut d);
            d[0]
        }
    };
    d[0] = S::c(0.0);
    (d, omega)
}

type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

#[repr(C)]
struct Callbacks {
    logger: Option<Logger>,
    allocate: *const c_void,
    free: *const c_void,
    step_finished: *const c_void,
    env: *mut c_void,
}

struct Instance {
    model: IbrModel,
    port: Port,
    /// An operator's export ([`Audience::Operator`]): no call reads or sets the states,
    /// their derivatives or directional derivatives.
    sealed: bool,
    /// The three-phase port's inputs i_abc (A).
    i_abc: [f64; 3],
    emt: bool,
    frozen: Option<f64>,
    /// Block states, δ first (held at 0).
    x: Vec<f64>,
    u: [f64; 2],
    t: f64,
    initialised: bool,
    logger: Option<Logger>,
    env: *mut c_void,
    name: CString,
}

const OK: c_int = 0;
const WARNING: c_int = 1;
const ERROR: c_int = 3;
const FATAL: c_int = 4;

impl Instance {
    /// The error of `call` on a sealed instance (`None`: the call may proceed).
    fn sealed(&self, call: &str) -> Option<c_int> {
        self.sealed
            .then(|| self.error(&format!("{call}: this FMU is an operator's export: its states, derivatives and directional derivatives are not exposed")))
    }

    fn log(&self, status: c_int, msg: &str) {
        if let (Some(l), Ok(m)) = (self.logger, CString::new(msg.replace('%', "%%"))) {
            // SAFETY: the importer's logger, with NUL-terminated strings and no format arguments.
            unsafe {
                l(
                    self.env,
                    self.name.as_ptr(),
                    status,
                    c"logStatusError".as_ptr(),
                    m.as_ptr(),
                )
            };
        }
    }
    fn error(&self, msg: &str) -> c_int {
        self.log(ERROR, msg);
        ERROR
    }
    fn nx(&self) -> usize {
        n_states(&self.model)
    }
    fn eval(&self) -> (Vec<f64>, f64) {
        eval(
            &self.model,
            self.port,
            self.frozen,
            &self.x,
            self.u,
            self.i_abc,
        )
    }
    /// The d-q inputs at the state's angle (the three-phase port's Park transform).
    fn u_dq(&self) -> [f64; 2] {
        match self.port {
            Port::Dq => self.u,
            Port::Abc => park(self.x[0], &self.i_abc),
        }
    }
    /// The initial guess ([`grid_sim::dynamics::nominal_block`]).
    fn guess(&mut self) {
        self.x = nominal_block(&self.model);
    }
    /// The steady state for the current inputs
    /// ([`grid_sim::dynamics::block_steady_state`]), then the slow states frozen if
    /// `emt_time_scale`.
    fn initialise(&mut self) -> c_int {
        self.x[0] = 0.0;
        let u = self.u_dq();
        let mut status = OK;
        match block_steady_state(&self.model, DEFAULT_V_DC, [-u[0], -u[1]]) {
            Some(x) => self.x = x,
            None => {
                self.log(WARNING, "no steady state found for the inputs at initialisation; starting from the nominal guess");
                status = WARNING;
            }
        }
        self.frozen = None;
        if self.emt {
            let (_, w) = self.eval();
            self.frozen = Some(w);
        }
        self.initialised = true;
        status
    }
    fn step(&mut self, h: f64) {
        let n = ((h / MAX_INTERNAL_STEP).ceil() as usize).max(1);
        let dt = h / n as f64;
        for _ in 0..n {
            let x0 = self.x.clone();
            let f = |x: &[f64]| eval(&self.model, self.port, self.frozen, x, self.u, self.i_abc).0;
            let add = |k: &[f64], c: f64| -> Vec<f64> {
                x0.iter().zip(k).map(|(a, b)| a + c * b).collect()
            };
            let k1 = f(&x0);
            let k2 = f(&add(&k1, dt / 2.0));
            let k3 = f(&add(&k2, dt / 2.0));
            let k4 = f(&add(&k3, dt));
            for i in 0..x0.len() {
                self.x[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        if self.port == Port::Abc {
            // θ kept in [0, 2π): its rounding stays that of one turn, however long the run.
            self.x[0] = self.x[0].rem_euclid(std::f64::consts::TAU);
        }
        self.t += h;
    }
    fn get(&self, r: u32) -> Option<f64> {
        let nc = n_control(&self.model);
        let vo = [self.x[nc + filter::V_OD], self.x[nc + filter::V_OQ]];
        match (self.port, r) {
            (_, vr::OMEGA) => Some(self.eval().1),
            (Port::Abc, k) if (vr::I_ABC..vr::I_ABC + 3).contains(&k) => {
                Some(self.i_abc[(k - vr::I_ABC) as usize])
            }
            (Port::Abc, k) if (vr::V_ABC..vr::V_ABC + 3).contains(&k) => {
                Some(inv_park(self.x[0], vo)[(k - vr::V_ABC) as usize])
            }
            (Port::Abc, _) => None,
            (Port::Dq, r) => self.get_dq(r),
        }
    }
    fn get_dq(&self, r: u32) -> Option<f64> {
        let nc = n_control(&self.model);
        let nx = self.nx() as u32;
        match r {
            vr::I_OD => Some(self.u[0]),
            vr::I_OQ => Some(self.u[1]),
            vr::V_OD => Some(self.x[nc + filter::V_OD]),
            vr::V_OQ => Some(self.x[nc + filter::V_OQ]),
            _ if self.sealed => None,
            k if (vr::STATE..vr::STATE + nx).contains(&k) => {
                Some(self.x[1 + (k - vr::STATE) as usize])
            }
            k if (vr::DER..vr::DER + nx).contains(&k) => {
                Some(self.eval().0[1 + (k - vr::DER) as usize])
            }
            _ => None,
        }
    }
}

/// d/dt of the block and ω_n on `port`: on the d-q port [`rhs`] (δ held); on the
/// three-phase port the inputs i_abc at the state's angle θ = x[0], and θ̇ = ω_n.
fn eval(
    model: &IbrModel,
    port: Port,
    frozen: Option<f64>,
    x: &[f64],
    u: [f64; 2],
    i_abc: [f64; 3],
) -> (Vec<f64>, f64) {
    match port {
        Port::Dq => rhs(model, frozen, x, u),
        Port::Abc => {
            let (mut d, w) = rhs(model, frozen, x, park(x[0], &i_abc));
            d[0] = w;
            (d, w)
        }
    }
}

/// The payload of this library's slot (`sei_ibr::embed`'s layout), `None` for the
/// template. Private to the FMU: the toolkit's API has no function that reads a slot.
fn unmask(slot: &[u8; SLOT_LEN]) -> Option<Vec<u8>> {
    use sha2::{Digest, Sha256};
    let key: [u8; 32] = slot[MARKER.len()..MARKER.len() + 32].try_into().ok()?;
    let len: [u8; 4] = slot[MARKER.len() + 32..HEADER_LEN].try_into().ok()?;
    let n = u32::from_le_bytes(len) as usize;
    let body = slot.get(HEADER_LEN..HEADER_LEN.checked_add(n)?)?;
    if n == 0 {
        return None;
    }
    let mut out = Vec::with_capacity(n);
    for (block, chunk) in body.chunks(32).enumerate() {
        let pad = Sha256::new()
            .chain_update(key)
            .chain_update((block as u64).to_le_bytes())
            .finalize();
        out.extend(chunk.iter().zip(pad.iter()).map(|(a, b)| a ^ b));
    }
    Some(out)
}

/// The embedded inverter, its port, its audience and the payload (the instantiation
/// token's input).
fn params() -> Result<(IbrModel, Port, Audience, Vec<u8>), String> {
    // SAFETY: a plain read of this library's own static; volatile, so the compiler does not
    // fold the bytes it was built with into the code (the export rewrites them).
    let slot: [u8; SLOT_LEN] = unsafe { std::ptr::read_volatile(&SEI_IBR_PARAMS) };
    let payload = unmask(&slot)
        .ok_or("this library holds no parameters: it is the template, not an exported FMU")?;
    let (port, audience, json) = sei_ibr::fmu::split_payload(&payload)
        .ok_or("the embedded parameters are not of this library's format")?;
    let text = std::str::from_utf8(json)
        .map_err(|_| "the embedded parameters are not UTF-8".to_string())?;
    let p = sei_ibr::parse_ibr(text).map_err(|e| format!("the embedded parameters: {e}"))?;
    let model = match p {
        sei_ibr::IbrParams::Gfm(g) => IbrModel::Gfm(g),
        sei_ibr::IbrParams::Gfl(g) => IbrModel::Gfl(g),
    };
    Ok((model, port, audience, payload))
}

unsafe fn inst<'a>(c: *mut c_void) -> Option<&'a mut Instance> {
    // SAFETY: `c` is null or a pointer this library returned from fmi2Instantiate.
    unsafe { (c as *mut Instance).as_mut() }
}

unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        return Some(&[]);
    }
    // SAFETY: the importer passes arrays of `n` elements (FMI 2.0 §2.1.7).
    (!p.is_null()).then(|| unsafe { std::slice::from_raw_parts(p, n) })
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        return Some(&mut []);
    }
    // SAFETY: as `slice`.
    (!p.is_null()).then(|| unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// FMI 2.0 §2.1.4.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// FMI 2.0 §2.1.4.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// FMI 2.0 §2.1.5: refuses a token that is not this library's.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    name: *const c_char,
    kind: c_int,
    guid: *const c_char,
    _resources: *const c_char,
    functions: *const c_void,
    _visible: c_int,
    _logging: c_int,
) -> *mut c_void {
    // SAFETY: the importer's callback structure (FMI 2.0 §2.1.5) or null.
    let cb = unsafe { (functions as *const Callbacks).as_ref() };
    let name_c = if name.is_null() {
        CString::default()
    } else {
        // SAFETY: NUL-terminated, from the importer.
        unsafe { CStr::from_ptr(name) }.to_owned()
    };
    let logger = cb.and_then(|c| c.logger);
    let env = cb.map_or(std::ptr::null_mut(), |c| c.env);
    let refuse = |msg: &str| {
        if let (Some(l), Ok(m)) = (logger, CString::new(msg.replace('%', "%%"))) {
            // SAFETY: the importer's logger, NUL-terminated strings, no format arguments.
            unsafe {
                l(
                    env,
                    name_c.as_ptr(),
                    ERROR,
                    c"logStatusError".as_ptr(),
                    m.as_ptr(),
                )
            };
        }
        std::ptr::null_mut()
    };
    let (model, port, audience, payload) = match params() {
        Err(e) => return refuse(&e),
        Ok(p) => p,
    };
    // fmi2ModelExchange = 0: the three-phase and the operator's exports declare
    // co-simulation only.
    if port == Port::Abc && kind == 0 {
        return refuse("this FMU's three-phase port is for co-simulation only");
    }
    if audience == Audience::Operator && kind == 0 {
        return refuse("this FMU is an operator's export: co-simulation only");
    }
    let want = token(&payload);
    // SAFETY: NUL-terminated, from the importer.
    let got = (!guid.is_null()).then(|| {
        unsafe { CStr::from_ptr(guid) }
            .to_string_lossy()
            .into_owned()
    });
    if got.as_deref() != Some(want.as_str()) {
        return refuse(&format!(
            "the guid {got:?} is not this FMU's ({want}): modelDescription.xml and binary are of different exports"
        ));
    }
    let mut i = Instance {
        model,
        port,
        sealed: audience == Audience::Operator,
        i_abc: [0.0; 3],
        emt: false,
        frozen: None,
        x: Vec::new(),
        u: [0.0, 0.0],
        t: 0.0,
        initialised: false,
        logger,
        env,
        name: name_c.clone(),
    };
    i.guess();
    Box::into_raw(Box::new(i)) as *mut c_void
}

/// FMI 2.0 §2.1.5.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: returned by fmi2Instantiate, freed once.
        drop(unsafe { Box::from_raw(c as *mut Instance) });
    }
}

/// Every call's body runs under `catch_unwind`: a panic here must not abort the importer's
/// process (panics do not cross `extern "C"`); it returns fmi2Fatal instead.
macro_rules! with {
    ($c:expr, $i:ident, $body:block) => {{
        // SAFETY: see `inst`.
        match unsafe { inst($c) } {
            None => ERROR,
            Some($i) => {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> c_int { $body }))
                    .unwrap_or(FATAL)
            }
        }
    }};
}

/// FMI 2.0 §2.1.5.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    _on: c_int,
    _n: usize,
    _cats: *const *const c_char,
) -> c_int {
    with!(c, _i, { OK })
}

/// FMI 2.0 §2.1.6.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tol_def: c_int,
    _tol: f64,
    start: f64,
    _stop_def: c_int,
    _stop: f64,
) -> c_int {
    with!(c, i, {
        i.t = start;
        OK
    })
}

/// FMI 2.0 §2.1.6.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> c_int {
    with!(c, _i, { OK })
}

/// FMI 2.0 §2.1.6: the steady state for the inputs set so far.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> c_int {
    with!(c, i, { i.initialise() })
}

/// FMI 2.0 §2.1.6.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> c_int {
    with!(c, _i, { OK })
}

/// FMI 2.0 §2.1.6.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> c_int {
    with!(c, i, {
        i.emt = false;
        i.frozen = None;
        i.u = [0.0, 0.0];
        i.i_abc = [0.0; 3];
        i.t = 0.0;
        i.initialised = false;
        i.guess();
        OK
    })
}

/// FMI 2.0 §2.1.7.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    out: *mut f64,
) -> c_int {
    with!(c, i, {
        // SAFETY: arrays of n elements.
        let (Some(vrs), Some(out)) = (unsafe { slice(vrs, n) }, unsafe { slice_mut(out, n) })
        else {
            return i.error("fmi2GetReal: null array");
        };
        for (r, o) in vrs.iter().zip(out.iter_mut()) {
            match i.get(*r) {
                Some(v) => *o = v,
                None => {
                    return i.error(&format!(
                        "fmi2GetReal: no real variable has value reference {r}"
                    ))
                }
            }
        }
        OK
    })
}

/// FMI 2.0 §2.1.7: the inputs (any time) and nothing else.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *const f64,
) -> c_int {
    with!(c, i, {
        // SAFETY: arrays of n elements.
        let (Some(vrs), Some(values)) = (unsafe { slice(vrs, n) }, unsafe { slice(values, n) })
        else {
            return i.error("fmi2SetReal: null array");
        };
        for (r, v) in vrs.iter().zip(values) {
            if !v.is_finite() {
                return i.error(&format!(
                    "fmi2SetReal: value reference {r}: {v} is not finite"
                ));
            }
            match (i.port, *r) {
                (Port::Dq, vr::I_OD) => i.u[0] = *v,
                (Port::Dq, vr::I_OQ) => i.u[1] = *v,
                (Port::Abc, k) if (vr::I_ABC..vr::I_ABC + 3).contains(&k) => {
                    i.i_abc[(k - vr::I_ABC) as usize] = *v
                }
                (_, r) => {
                    return i.error(&format!("fmi2SetReal: value reference {r} is not an input"))
                }
            }
        }
        OK
    })
}

/// FMI 2.0 §2.1.7: `emt_time_scale`.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    out: *mut c_int,
) -> c_int {
    with!(c, i, {
        // SAFETY: arrays of n elements.
        let (Some(vrs), Some(out)) = (unsafe { slice(vrs, n) }, unsafe { slice_mut(out, n) })
        else {
            return i.error("fmi2GetBoolean: null array");
        };
        for (r, o) in vrs.iter().zip(out.iter_mut()) {
            if *r != vr::EMT || i.port == Port::Abc {
                return i.error(&format!(
                    "fmi2GetBoolean: no Boolean has value reference {r}"
                ));
            }
            *o = i.emt as c_int;
        }
        OK
    })
}

/// FMI 2.0 §2.1.7: `emt_time_scale`, before initialisation ends.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *const c_int,
) -> c_int {
    with!(c, i, {
        // SAFETY: arrays of n elements.
        let (Some(vrs), Some(values)) = (unsafe { slice(vrs, n) }, unsafe { slice(values, n) })
        else {
            return i.error("fmi2SetBoolean: null array");
        };
        for (r, v) in vrs.iter().zip(values) {
            // The three-phase port has no emt_time_scale (its model description lists none).
            if *r != vr::EMT || i.port == Port::Abc {
                return i.error(&format!(
                    "fmi2SetBoolean: no Boolean has value reference {r}"
                ));
            }
            if i.initialised {
                return i.error("fmi2SetBoolean: emt_time_scale is fixed after initialisation");
            }
            i.emt = *v != 0;
        }
        OK
    })
}

macro_rules! no_variables {
    ($name:ident, $t:ty) => {
        /// FMI 2.0 §2.1.7: this FMU has no variables of this type.
        ///
        /// # Safety
        /// FMI 2.0 calling convention.
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: *mut c_void,
            _vrs: *const u32,
            n: usize,
            _v: $t,
        ) -> c_int {
            with!(c, i, {
                if n == 0 {
                    OK
                } else {
                    i.error(concat!(
                        stringify!($name),
                        ": this FMU has no such variables"
                    ))
                }
            })
        }
    };
}
no_variables!(fmi2GetInteger, *mut c_int);
no_variables!(fmi2SetInteger, *const c_int);
no_variables!(fmi2GetString, *mut *const c_char);
no_variables!(fmi2SetString, *const *const c_char);

macro_rules! unsupported {
    ($name:ident, $($arg:ty),*) => {
        /// Not supported by this FMU (declared so in modelDescription.xml).
        ///
        /// # Safety
        /// FMI 2.0 calling convention.
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut c_void, $(_: $arg),*) -> c_int {
            with!(c, i, { i.error(concat!(stringify!($name), " is not supported by this FMU")) })
        }
    };
}
unsupported!(fmi2GetFMUstate, *mut *mut c_void);
unsupported!(fmi2SetFMUstate, *mut c_void);
unsupported!(fmi2FreeFMUstate, *mut *mut c_void);
unsupported!(fmi2SerializedFMUstateSize, *mut c_void, *mut usize);
unsupported!(fmi2SerializeFMUstate, *mut c_void, *mut u8, usize);
unsupported!(fmi2DeSerializeFMUstate, *const u8, usize, *mut *mut c_void);
unsupported!(
    fmi2SetRealInputDerivatives,
    *const u32,
    usize,
    *const c_int,
    *const f64
);
unsupported!(
    fmi2GetRealOutputDerivatives,
    *const u32,
    usize,
    *const c_int,
    *mut f64
);
unsupported!(fmi2CancelStep,);
unsupported!(fmi2GetStatus, c_int, *mut c_int);
unsupported!(fmi2GetRealStatus, c_int, *mut f64);
unsupported!(fmi2GetIntegerStatus, c_int, *mut c_int);
unsupported!(fmi2GetStringStatus, c_int, *mut *const c_char);

/// FMI 2.0 §4.2.3: the simulation never terminates on its own.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: *mut c_void,
    _kind: c_int,
    out: *mut c_int,
) -> c_int {
    with!(c, i, {
        if out.is_null() {
            return i.error("fmi2GetBooleanStatus: null pointer");
        }
        // SAFETY: checked non-null.
        unsafe { *out = 0 };
        OK
    })
}

/// FMI 2.0 §2.1.9: exact, by forward-mode AD of the block. Knowns: states and inputs;
/// unknowns: state derivatives and outputs.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    unknowns: *const u32,
    n_unknown: usize,
    knowns: *const u32,
    n_known: usize,
    seed: *const f64,
    out: *mut f64,
) -> c_int {
    with!(c, i, {
        if let Some(e) = i.sealed("fmi2GetDirectionalDerivative") {
            return e;
        }
        // SAFETY: arrays of the given lengths.
        let arrays = unsafe {
            (
                slice(unknowns, n_unknown),
                slice(knowns, n_known),
                slice(seed, n_known),
                slice_mut(out, n_unknown),
            )
        };
        let (Some(unk), Some(kn), Some(seed), Some(out)) = arrays else {
            return i.error("fmi2GetDirectionalDerivative: null array");
        };
        let nx = i.nx() as u32;
        let mut x: Vec<Dual> = i.x.iter().map(|&v| Dual::c(v)).collect();
        let mut u = [Dual::c(i.u[0]), Dual::c(i.u[1])];
        for (r, s) in kn.iter().zip(seed) {
            match *r {
                vr::I_OD => u[0].d += s,
                vr::I_OQ => u[1].d += s,
                k if (vr::STATE..vr::STATE + nx).contains(&k) => {
                    x[1 + (k - vr::STATE) as usize].d += s
                }
                k => {
                    return i.error(&format!(
                        "fmi2GetDirectionalDerivative: {k} is not a state or an input"
                    ))
                }
            }
        }
        let (d, w) = rhs(&i.model, i.frozen, &x, u);
        let nc = n_control(&i.model);
        for (r, o) in unk.iter().zip(out.iter_mut()) {
            *o = match *r {
                vr::V_OD => x[nc + filter::V_OD].d,
                vr::V_OQ => x[nc + filter::V_OQ].d,
                vr::OMEGA => w.d,
                k if (vr::DER..vr::DER + nx).contains(&k) => d[1 + (k - vr::DER) as usize].d,
                k => {
                    return i.error(&format!(
                        "fmi2GetDirectionalDerivative: {k} is not a derivative or an output"
                    ))
                }
            };
        }
        OK
    })
}

/// FMI 2.0 §3.2.1.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetTime(c: *mut c_void, t: f64) -> c_int {
    with!(c, i, {
        i.t = t;
        OK
    })
}

/// FMI 2.0 §3.2.1.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetContinuousStates(c: *mut c_void, x: *const f64, n: usize) -> c_int {
    with!(c, i, {
        if let Some(e) = i.sealed("fmi2SetContinuousStates") {
            return e;
        }
        // SAFETY: an array of n elements.
        match unsafe { slice(x, n) } {
            Some(x) if n == i.nx() && x.iter().all(|v| v.is_finite()) => {
                i.x[1..].copy_from_slice(x);
                OK
            }
            _ => i.error(&format!(
                "fmi2SetContinuousStates: expected {} finite states",
                i.nx()
            )),
        }
    })
}

/// FMI 2.0 §3.2.2.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetContinuousStates(c: *mut c_void, x: *mut f64, n: usize) -> c_int {
    with!(c, i, {
        if let Some(e) = i.sealed("fmi2GetContinuousStates") {
            return e;
        }
        // SAFETY: an array of n elements.
        match unsafe { slice_mut(x, n) } {
            Some(x) if n == i.nx() => {
                x.copy_from_slice(&i.x[1..]);
                OK
            }
            _ => i.error(&format!(
                "fmi2GetContinuousStates: expected {} states",
                i.nx()
            )),
        }
    })
}

/// FMI 2.0 §3.2.2.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDerivatives(c: *mut c_void, dx: *mut f64, n: usize) -> c_int {
    with!(c, i, {
        if let Some(e) = i.sealed("fmi2GetDerivatives") {
            return e;
        }
        // SAFETY: an array of n elements.
        match unsafe { slice_mut(dx, n) } {
            Some(dx) if n == i.nx() => {
                dx.copy_from_slice(&i.eval().0[1..]);
                OK
            }
            _ => i.error(&format!("fmi2GetDerivatives: expected {} states", i.nx())),
        }
    })
}

/// FMI 2.0 §3.2.2: one per state.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
    c: *mut c_void,
    x: *mut f64,
    n: usize,
) -> c_int {
    with!(c, i, {
        if let Some(e) = i.sealed("fmi2GetNominalsOfContinuousStates") {
            return e;
        }
        // SAFETY: an array of n elements.
        match unsafe { slice_mut(x, n) } {
            Some(x) => {
                x.fill(1.0);
                OK
            }
            None => i.error("fmi2GetNominalsOfContinuousStates: null array"),
        }
    })
}

/// FMI 2.0 §3.2.2: no event indicators.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetEventIndicators(c: *mut c_void, _z: *mut f64, n: usize) -> c_int {
    with!(c, i, {
        if n == 0 {
            OK
        } else {
            i.error("fmi2GetEventIndicators: this FMU has none")
        }
    })
}

/// FMI 2.0 §3.2.2.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterEventMode(c: *mut c_void) -> c_int {
    with!(c, _i, { OK })
}

#[repr(C)]
struct EventInfo {
    new_discrete_states_needed: c_int,
    terminate_simulation: c_int,
    nominals_changed: c_int,
    values_changed: c_int,
    next_event_time_defined: c_int,
    next_event_time: f64,
}

/// FMI 2.0 §3.2.2: no discrete states, no time events.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2NewDiscreteStates(c: *mut c_void, info: *mut c_void) -> c_int {
    with!(c, i, {
        // SAFETY: the importer's fmi2EventInfo or null.
        match unsafe { (info as *mut EventInfo).as_mut() } {
            Some(e) => {
                *e = EventInfo {
                    new_discrete_states_needed: 0,
                    terminate_simulation: 0,
                    nominals_changed: 0,
                    values_changed: 0,
                    next_event_time_defined: 0,
                    next_event_time: 0.0,
                };
                OK
            }
            None => i.error("fmi2NewDiscreteStates: null pointer"),
        }
    })
}

/// FMI 2.0 §3.2.2.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(c: *mut c_void) -> c_int {
    with!(c, _i, { OK })
}

/// FMI 2.0 §3.2.2: no step events.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
    c: *mut c_void,
    _no: c_int,
    enter: *mut c_int,
    term: *mut c_int,
) -> c_int {
    with!(c, i, {
        if enter.is_null() || term.is_null() {
            return i.error("fmi2CompletedIntegratorStep: null pointer");
        }
        // SAFETY: checked non-null.
        unsafe {
            *enter = 0;
            *term = 0;
        }
        OK
    })
}

/// FMI 2.0 §4.2.2: RK4 over the step, inputs held.
///
/// # Safety
/// FMI 2.0 calling convention.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: *mut c_void, _t: f64, h: f64, _no: c_int) -> c_int {
    with!(c, i, {
        if !(h > 0.0 && h.is_finite()) {
            return i.error(&format!(
                "fmi2DoStep: the step {h} is not a positive number"
            ));
        }
        if h / MAX_INTERNAL_STEP > 1e6 {
            return i.error(&format!(
                "fmi2DoStep: the step {h} s is more than 10^6 internal steps of {MAX_INTERNAL_STEP} s"
            ));
        }
        i.step(h);
        if i.x.iter().any(|v| !v.is_finite()) {
            return i.error("fmi2DoStep: the state is no longer finite");
        }
        OK
    })
}

//! The solve loop: problem validation, the FFI callbacks, option handling and the problem handle.

use std::ffi::CString;
use std::os::raw::c_int;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use exo_ipopt_sys as sys;
use sys::{Bool, Index, Number, UserDataPtr};

use super::{
    CallStats, EvalError, EvalResult, EvalStats, HessianMode, IPOPT_INF, Interrupt, IpoptError, Iteration, NlpProblem,
    OptionValue, Progress, ProgressPrinter, Settings, Solution, SolveInfo, SolveStatus, SparsityPattern, StopReason,
};

/// Serialises every use of Ipopt in the process: Debian's Ipopt 3.11 uses sequential MUMPS, whose global
/// state (`DMUMPS_LOAD_INIT`) crashes the process with a Fortran runtime error when two solves run in
/// parallel threads. Solves from different threads therefore queue here (a solve started from inside a
/// callback would deadlock).
static IPOPT_LOCK: Mutex<()> = Mutex::new(());

fn ipopt_lock() -> MutexGuard<'static, ()> {
    IPOPT_LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

const TRUE: Bool = sys::IPOPT_TRUE;
const FALSE: Bool = sys::IPOPT_FALSE;

/// Owned `IpoptProblem`, freed on drop.
struct Handle(sys::IpoptProblem);

impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: the pointer came from CreateIpoptProblem, is non-null and is freed exactly once.
        unsafe { sys::FreeIpoptProblem(self.0) }
    }
}

impl Handle {
    fn add_option(&self, name: &str, value: &OptionValue) -> Result<(), IpoptError> {
        let err = |reason: &str| IpoptError::InvalidOption {
            name: name.to_owned(),
            value: value.to_string(),
            reason: reason.to_owned(),
        };
        let key = CString::new(name).map_err(|_| err("the name contains a NUL byte"))?;
        // SAFETY: handle is valid; Ipopt copies the NUL-terminated strings and does not write through them.
        let ok = unsafe {
            match value {
                OptionValue::Str(s) => {
                    let val = CString::new(s.as_str()).map_err(|_| err("the value contains a NUL byte"))?;
                    sys::AddIpoptStrOption(self.0, key.as_ptr() as *mut _, val.as_ptr() as *mut _)
                }
                OptionValue::Int(i) => {
                    let i = c_int::try_from(*i).map_err(|_| err("the integer does not fit in a C int"))?;
                    let ok = sys::AddIpoptIntOption(self.0, key.as_ptr() as *mut _, i);
                    if ok == FALSE {
                        // A TOML integer for a numeric option (`bound_push = 1`): retry as a number.
                        sys::AddIpoptNumOption(self.0, key.as_ptr() as *mut _, f64::from(i))
                    } else {
                        ok
                    }
                }
                OptionValue::Num(x) => sys::AddIpoptNumOption(self.0, key.as_ptr() as *mut _, *x),
            }
        };
        if ok == FALSE {
            return Err(err("unknown option name, wrong value type, or value out of range / not a valid setting \
                 (see Ipopt's message above and its options documentation)"));
        }
        Ok(())
    }

    fn apply(&self, settings: &Settings, hessian: HessianMode) -> Result<(), IpoptError> {
        // Suppress Ipopt's banner unless the user asked for it.
        if !settings.options.contains_key("sb") {
            self.add_option("sb", &OptionValue::Str("yes".into()))?;
        }
        // Ipopt 3.11 reads `ipopt.opt` from the working directory at IpoptSolve, overriding our options;
        // a run must depend on the problem file only, so disable it unless asked for explicitly.
        if !settings.options.contains_key("option_file_name") {
            self.add_option("option_file_name", &OptionValue::Str(String::new()))?;
        }
        for (name, value) in settings.ipopt_options() {
            self.add_option(&name, &value)?;
        }
        let approx = match hessian {
            HessianMode::LimitedMemory => "limited-memory",
            _ => "exact",
        };
        self.add_option("hessian_approximation", &OptionValue::Str(approx.into()))
    }
}

/// Checks the settings against Ipopt on a throwaway problem.
pub(crate) fn validate_settings(settings: &Settings) -> Result<(), IpoptError> {
    let mode = settings.hessian_mode()?;
    let _lock = ipopt_lock();
    let mut lo = [0.0];
    let mut hi = [1.0];
    // SAFETY: valid sizes and bound arrays (copied by Ipopt); callbacks are never invoked without IpoptSolve.
    let raw = unsafe {
        sys::CreateIpoptProblem(
            1,
            lo.as_mut_ptr(),
            hi.as_mut_ptr(),
            0,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
            0,
            0,
            Some(dummy_f),
            Some(dummy_g),
            Some(dummy_grad),
            Some(dummy_jac),
            Some(dummy_h),
        )
    };
    if raw.is_null() {
        return Err(IpoptError::CreateFailed);
    }
    Handle(raw).apply(settings, mode)
}

unsafe extern "C" fn dummy_f(_: Index, _: *mut Number, _: Bool, _: *mut Number, _: UserDataPtr) -> Bool {
    FALSE
}
unsafe extern "C" fn dummy_grad(_: Index, _: *mut Number, _: Bool, _: *mut Number, _: UserDataPtr) -> Bool {
    FALSE
}
unsafe extern "C" fn dummy_g(_: Index, _: *mut Number, _: Bool, _: Index, _: *mut Number, _: UserDataPtr) -> Bool {
    FALSE
}
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn dummy_jac(
    _: Index,
    _: *mut Number,
    _: Bool,
    _: Index,
    _: Index,
    _: *mut Index,
    _: *mut Index,
    _: *mut Number,
    _: UserDataPtr,
) -> Bool {
    FALSE
}
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn dummy_h(
    _: Index,
    _: *mut Number,
    _: Bool,
    _: Number,
    _: Index,
    _: *mut Number,
    _: Bool,
    _: Index,
    _: *mut Index,
    _: *mut Index,
    _: *mut Number,
    _: UserDataPtr,
) -> Bool {
    FALSE
}

/// Solves `problem` with `settings`, printing progress to stderr if `settings.progress`.
///
/// Returns `Ok` whenever Ipopt ran, whatever the [`SolveStatus`]; `Err` for invalid options or problem
/// definitions and for panicking callbacks.
pub fn solve<P: NlpProblem>(problem: &mut P, settings: &Settings) -> Result<Solution, IpoptError> {
    Solver::new(settings.clone()).solve(problem)
}

/// A configured solver: settings plus an optional progress callback and interrupt flag.
pub struct Solver<'a> {
    settings: Settings,
    progress: Option<Box<dyn Progress + 'a>>,
    interrupt: Option<Interrupt>,
}

impl<'a> Solver<'a> {
    /// A solver with these settings; progress goes to [`ProgressPrinter`] if `settings.progress`.
    pub fn new(settings: Settings) -> Self {
        let progress: Option<Box<dyn Progress + 'a>> =
            if settings.progress { Some(Box::new(ProgressPrinter::default())) } else { None };
        Self { settings, progress, interrupt: None }
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Replaces the progress reporter (a [`Progress`] or a closure `FnMut(&Iteration) -> bool`).
    pub fn progress(mut self, progress: impl Progress + 'a) -> Self {
        self.progress = Some(Box::new(progress));
        self
    }

    /// Disables progress reporting.
    pub fn quiet(mut self) -> Self {
        self.progress = None;
        self
    }

    /// Stops the solve cleanly when this flag is set (see [`Interrupt::ctrl_c`]).
    pub fn interrupt(mut self, interrupt: Interrupt) -> Self {
        self.interrupt = Some(interrupt);
        self
    }

    /// Runs Ipopt on `problem`. See [`solve`].
    pub fn solve<P: NlpProblem>(&mut self, problem: &mut P) -> Result<Solution, IpoptError> {
        let n = problem.n();
        let m = problem.m();
        let to_index = |v: usize, what: &str| {
            Index::try_from(v)
                .map_err(|_| IpoptError::InvalidProblem(format!("{what} = {v} exceeds Ipopt's Index range")))
        };
        let n_i = to_index(n, "n")?;
        let m_i = to_index(m, "m")?;
        if n == 0 {
            return Err(IpoptError::InvalidProblem("the problem has no variables (n = 0)".into()));
        }

        // Bounds.
        let (mut x_l, mut x_u, mut g_l, mut g_u) = (vec![0.0; n], vec![0.0; n], vec![0.0; m], vec![0.0; m]);
        problem.bounds(&mut x_l, &mut x_u, &mut g_l, &mut g_u);
        let lo_inf = match self.settings.options.get("nlp_lower_bound_inf") {
            Some(OptionValue::Num(v)) => *v,
            _ => -IPOPT_INF,
        };
        let hi_inf = match self.settings.options.get("nlp_upper_bound_inf") {
            Some(OptionValue::Num(v)) => *v,
            _ => IPOPT_INF,
        };
        check_bounds("variable", &mut x_l, &mut x_u, lo_inf, hi_inf)?;
        check_bounds("constraint", &mut g_l, &mut g_u, lo_inf, hi_inf)?;

        // Starting point.
        let mut x = vec![0.0; n];
        problem.initial_point(&mut x);
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(IpoptError::InvalidProblem(format!("initial point x[{i}] = {} is not finite", x[i])));
        }

        // Structures.
        let jac = problem.jacobian_structure();
        let jac = convert_structure("Jacobian", &jac, m, n, false)?;
        let mode = match (self.settings.hessian_mode()?, problem.hessian_structure()) {
            (HessianMode::LimitedMemory, _) | (HessianMode::Auto, None) => (HessianMode::LimitedMemory, None),
            (HessianMode::Exact | HessianMode::Auto, Some(h)) => {
                (HessianMode::Exact, Some(convert_structure("Hessian", &h, n, n, true)?))
            }
            (HessianMode::Exact, None) => {
                return Err(IpoptError::InvalidProblem(
                    "hessian = \"exact\" was requested but the problem provides no hessian_structure".into(),
                ));
            }
        };
        let (hessian_mode, hess) = mode;
        let nele_jac = to_index(jac.0.len(), "Jacobian nonzeros")?;
        let nele_hess = to_index(hess.as_ref().map_or(0, |h| h.0.len()), "Hessian nonzeros")?;

        let _lock = ipopt_lock();
        // SAFETY: sizes match the bound arrays (Ipopt copies them); all callbacks are valid for P.
        let raw = unsafe {
            sys::CreateIpoptProblem(
                n_i,
                x_l.as_mut_ptr(),
                x_u.as_mut_ptr(),
                m_i,
                g_l.as_mut_ptr(),
                g_u.as_mut_ptr(),
                nele_jac,
                nele_hess,
                0,
                Some(eval_f::<P>),
                Some(eval_g::<P>),
                Some(eval_grad_f::<P>),
                Some(eval_jac_g::<P>),
                Some(eval_h::<P>),
            )
        };
        if raw.is_null() {
            return Err(IpoptError::CreateFailed);
        }
        let handle = Handle(raw);
        handle.apply(&self.settings, hessian_mode)?;
        // SAFETY: valid handle and callback.
        unsafe { sys::SetIntermediateCallback(handle.0, Some(intermediate::<P>)) };

        let mut ctx = Ctx {
            problem,
            n,
            m,
            jac,
            hess,
            stats: EvalStats::default(),
            progress: match self.progress.as_mut() {
                Some(p) => Some(&mut **p),
                None => None,
            },
            interrupt: self.interrupt.clone(),
            start: Instant::now(),
            iterations: 0,
            stop_reason: None,
            panic: None,
            last_eval_error: None,
        };
        let (mut g, mut lambda, mut z_l, mut z_u) = (vec![0.0; m], vec![0.0; m], vec![0.0; n], vec![0.0; n]);
        if ctx.problem.initial_multipliers(&mut lambda, &mut z_l, &mut z_u) {
            for (what, v) in [("lambda", &lambda), ("z_l", &z_l), ("z_u", &z_u)] {
                if let Some(i) = v.iter().position(|v| !v.is_finite()) {
                    return Err(IpoptError::InvalidProblem(format!(
                        "initial multiplier {what}[{i}] = {} is not finite",
                        v[i]
                    )));
                }
            }
        }
        let mut objective = f64::NAN;
        let start = Instant::now();
        ctx.start = start;
        let status = {
            let user_data = &mut ctx as *mut Ctx<'_, P> as UserDataPtr;
            // SAFETY: every array has the size Ipopt expects (n or m); `user_data` points to `ctx`, which
            // outlives the call and is only accessed through this pointer until IpoptSolve returns.
            unsafe {
                sys::IpoptSolve(
                    handle.0,
                    x.as_mut_ptr(),
                    g.as_mut_ptr(),
                    &mut objective,
                    lambda.as_mut_ptr(),
                    z_l.as_mut_ptr(),
                    z_u.as_mut_ptr(),
                    user_data,
                )
            }
        };
        let wall_time = start.elapsed();
        drop(handle);
        if let Some(msg) = ctx.panic {
            return Err(IpoptError::CallbackPanicked(msg));
        }
        Ok(Solution {
            status: SolveStatus::from_raw(status),
            x,
            g,
            lambda,
            z_l,
            z_u,
            objective,
            info: SolveInfo {
                iterations: ctx.iterations,
                wall_time,
                evals: ctx.stats,
                hessian: hessian_mode,
                stop_reason: ctx.stop_reason,
                last_eval_error: ctx.last_eval_error,
            },
        })
    }
}

fn check_bounds(what: &str, lo: &mut [f64], hi: &mut [f64], lo_inf: f64, hi_inf: f64) -> Result<(), IpoptError> {
    for (i, (l, u)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
        if l.is_nan() || u.is_nan() {
            return Err(IpoptError::InvalidProblem(format!("{what} bound {i} is NaN")));
        }
        if *l > *u {
            return Err(IpoptError::InvalidProblem(format!(
                "{what} bounds {i} are inconsistent: lower {l} > upper {u}"
            )));
        }
        if *l == f64::INFINITY || *u == f64::NEG_INFINITY {
            return Err(IpoptError::InvalidProblem(format!("{what} bounds {i} are infeasible: [{l}, {u}]")));
        }
        *l = l.max(lo_inf);
        *u = u.min(hi_inf);
    }
    Ok(())
}

type Structure = (Vec<Index>, Vec<Index>);

fn convert_structure(
    what: &str,
    s: &SparsityPattern,
    nrows: usize,
    ncols: usize,
    lower: bool,
) -> Result<Structure, IpoptError> {
    if s.rows.len() != s.cols.len() {
        return Err(IpoptError::InvalidProblem(format!(
            "{what} structure: {} row indices but {} column indices",
            s.rows.len(),
            s.cols.len()
        )));
    }
    let mut out = (Vec::with_capacity(s.nnz()), Vec::with_capacity(s.nnz()));
    for (k, (&r, &c)) in s.rows.iter().zip(&s.cols).enumerate() {
        if r >= nrows || c >= ncols {
            return Err(IpoptError::InvalidProblem(format!(
                "{what} structure: entry {k} at ({r}, {c}) is outside the {nrows}×{ncols} matrix"
            )));
        }
        if lower && c > r {
            return Err(IpoptError::InvalidProblem(format!(
                "{what} structure: entry {k} at ({r}, {c}) is above the diagonal; give the lower triangle (row ≥ col)"
            )));
        }
        // Fits: r < nrows ≤ Index::MAX was checked for n and m.
        out.0.push(r as Index);
        out.1.push(c as Index);
    }
    Ok(out)
}

/// State shared with the callbacks through Ipopt's `user_data`.
struct Ctx<'p, P> {
    problem: &'p mut P,
    n: usize,
    m: usize,
    jac: Structure,
    hess: Option<Structure>,
    stats: EvalStats,
    progress: Option<&'p mut dyn Progress>,
    interrupt: Option<Interrupt>,
    start: Instant,
    iterations: usize,
    stop_reason: Option<StopReason>,
    panic: Option<String>,
    last_eval_error: Option<String>,
}

#[derive(Clone, Copy)]
enum Kind {
    F,
    Grad,
    G,
    Jac,
    Hess,
}

impl<P: NlpProblem> Ctx<'_, P> {
    fn stats(&mut self, kind: Kind) -> &mut CallStats {
        match kind {
            Kind::F => &mut self.stats.f,
            Kind::Grad => &mut self.stats.grad,
            Kind::G => &mut self.stats.g,
            Kind::Jac => &mut self.stats.jac,
            Kind::Hess => &mut self.stats.hess,
        }
    }

    /// Runs one evaluation: timing, panic catching, error bookkeeping; returns Ipopt's Bool.
    fn run(&mut self, kind: Kind, f: impl FnOnce(&mut Self) -> EvalResult) -> Bool {
        if self.panic.is_some() {
            return FALSE;
        }
        let t0 = Instant::now();
        let result = catch_unwind(AssertUnwindSafe(|| f(self)));
        let dt = t0.elapsed();
        let failed = !matches!(result, Ok(Ok(())));
        match result {
            Ok(Ok(())) => {}
            Ok(Err(e)) => self.last_eval_error = Some(e.message),
            Err(payload) => {
                let msg = panic_message(payload.as_ref());
                self.last_eval_error = Some(format!("panic: {msg}"));
                self.panic = Some(msg);
                self.stop_reason = Some(StopReason::Panic);
            }
        }
        let st = self.stats(kind);
        st.calls += 1;
        st.time += dt;
        if failed {
            st.failures += 1;
            FALSE
        } else {
            TRUE
        }
    }

    fn new_x(&mut self, new_x: Bool, x: &[f64]) -> EvalResult {
        if new_x != FALSE { self.problem.new_point(x) } else { Ok(()) }
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_owned()
    }
}

fn finite(what: &str, v: &[f64]) -> EvalResult {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(EvalError::new(format!("{what}[{i}] = {} is not finite", v[i]))),
    }
}

/// # Safety
/// `ud` must be the `Ctx<P>` passed to IpoptSolve.
unsafe fn ctx<'c, P>(ud: UserDataPtr) -> &'c mut Ctx<'c, P> {
    // SAFETY: guaranteed by the caller; Ipopt calls back on the solving thread only, never reentrantly.
    unsafe { &mut *(ud as *mut Ctx<'c, P>) }
}

/// # Safety
/// `p` must be null (then `len` is ignored and an empty slice returned) or point to `len` valid f64.
unsafe fn slice<'s>(p: *const Number, len: usize) -> &'s [f64] {
    if p.is_null() || len == 0 { &[] } else { unsafe { std::slice::from_raw_parts(p, len) } }
}

/// # Safety
/// As [`slice`], for writable memory not aliased by any other slice in use.
unsafe fn slice_mut<'s>(p: *mut Number, len: usize) -> &'s mut [f64] {
    if p.is_null() || len == 0 { &mut [] } else { unsafe { std::slice::from_raw_parts_mut(p, len) } }
}

unsafe extern "C" fn eval_f<P: NlpProblem>(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    obj: *mut Number,
    ud: UserDataPtr,
) -> Bool {
    // SAFETY: Ipopt passes our user data and arrays of size n.
    let c = unsafe { ctx::<P>(ud) };
    if n as usize != c.n || x.is_null() || obj.is_null() {
        return FALSE;
    }
    let x = unsafe { slice(x, c.n) };
    c.run(Kind::F, |c| {
        c.new_x(new_x, x)?;
        let v = c.problem.objective(x)?;
        finite("objective", &[v])?;
        // SAFETY: obj is a valid, non-null output pointer.
        unsafe { *obj = v };
        Ok(())
    })
}

unsafe extern "C" fn eval_grad_f<P: NlpProblem>(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    grad: *mut Number,
    ud: UserDataPtr,
) -> Bool {
    let c = unsafe { ctx::<P>(ud) };
    if n as usize != c.n || x.is_null() || grad.is_null() {
        return FALSE;
    }
    let x = unsafe { slice(x, c.n) };
    let grad = unsafe { slice_mut(grad, c.n) };
    c.run(Kind::Grad, |c| {
        c.new_x(new_x, x)?;
        c.problem.gradient(x, grad)?;
        finite("gradient", grad)
    })
}

unsafe extern "C" fn eval_g<P: NlpProblem>(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    m: Index,
    g: *mut Number,
    ud: UserDataPtr,
) -> Bool {
    let c = unsafe { ctx::<P>(ud) };
    if n as usize != c.n || m as usize != c.m || x.is_null() || (g.is_null() && c.m > 0) {
        return FALSE;
    }
    let x = unsafe { slice(x, c.n) };
    let g = unsafe { slice_mut(g, c.m) };
    c.run(Kind::G, |c| {
        c.new_x(new_x, x)?;
        c.problem.constraints(x, g)?;
        finite("constraints", g)
    })
}

#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn eval_jac_g<P: NlpProblem>(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    m: Index,
    nele: Index,
    i_row: *mut Index,
    j_col: *mut Index,
    values: *mut Number,
    ud: UserDataPtr,
) -> Bool {
    let c = unsafe { ctx::<P>(ud) };
    let nnz = c.jac.0.len();
    if n as usize != c.n || m as usize != c.m || nele as usize != nnz {
        return FALSE;
    }
    if values.is_null() {
        if nnz > 0 && (i_row.is_null() || j_col.is_null()) {
            return FALSE;
        }
        return c.run(Kind::Jac, |c| {
            if nnz > 0 {
                // SAFETY: Ipopt provides arrays of nele_jac indices.
                unsafe {
                    std::ptr::copy_nonoverlapping(c.jac.0.as_ptr(), i_row, nnz);
                    std::ptr::copy_nonoverlapping(c.jac.1.as_ptr(), j_col, nnz);
                }
            }
            Ok(())
        });
    }
    if x.is_null() {
        return FALSE;
    }
    let x = unsafe { slice(x, c.n) };
    let vals = unsafe { slice_mut(values, nnz) };
    c.run(Kind::Jac, |c| {
        c.new_x(new_x, x)?;
        c.problem.jacobian_values(x, vals)?;
        finite("jacobian", vals)
    })
}

#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn eval_h<P: NlpProblem>(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    obj_factor: Number,
    m: Index,
    lambda: *mut Number,
    _new_lambda: Bool,
    nele: Index,
    i_row: *mut Index,
    j_col: *mut Index,
    values: *mut Number,
    ud: UserDataPtr,
) -> Bool {
    let c = unsafe { ctx::<P>(ud) };
    let Some(nnz) = c.hess.as_ref().map(|h| h.0.len()) else {
        return FALSE;
    };
    if n as usize != c.n || m as usize != c.m || nele as usize != nnz {
        return FALSE;
    }
    if values.is_null() {
        if nnz > 0 && (i_row.is_null() || j_col.is_null()) {
            return FALSE;
        }
        return c.run(Kind::Hess, |c| {
            if let Some(h) = &c.hess
                && nnz > 0
            {
                // SAFETY: Ipopt provides arrays of nele_hess indices.
                unsafe {
                    std::ptr::copy_nonoverlapping(h.0.as_ptr(), i_row, nnz);
                    std::ptr::copy_nonoverlapping(h.1.as_ptr(), j_col, nnz);
                }
            }
            Ok(())
        });
    }
    if x.is_null() || (lambda.is_null() && c.m > 0) {
        return FALSE;
    }
    let x = unsafe { slice(x, c.n) };
    let lambda = unsafe { slice(lambda, c.m) };
    let vals = unsafe { slice_mut(values, nnz) };
    c.run(Kind::Hess, |c| {
        c.new_x(new_x, x)?;
        c.problem.hessian_values(x, obj_factor, lambda, vals)?;
        finite("hessian", vals)
    })
}

#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn intermediate<P: NlpProblem>(
    alg_mod: Index,
    iter_count: Index,
    obj_value: Number,
    inf_pr: Number,
    inf_du: Number,
    mu: Number,
    d_norm: Number,
    regularization_size: Number,
    alpha_du: Number,
    alpha_pr: Number,
    ls_trials: Index,
    ud: UserDataPtr,
) -> Bool {
    let c = unsafe { ctx::<P>(ud) };
    if c.panic.is_some() {
        return FALSE;
    }
    let t0 = Instant::now();
    c.iterations = iter_count.max(0) as usize;
    let it = Iteration {
        iter: c.iterations,
        restoration: alg_mod == 1,
        objective: obj_value,
        inf_pr,
        inf_du,
        mu,
        d_norm,
        regularization: regularization_size,
        alpha_du,
        alpha_pr,
        ls_trials: ls_trials.max(0) as usize,
        elapsed: c.start.elapsed(),
    };
    let keep_going = match c.progress.as_mut() {
        None => Ok(true),
        Some(p) => catch_unwind(AssertUnwindSafe(|| p.on_iteration(&it))),
    };
    let keep_going = match keep_going {
        Ok(true) => {
            if c.interrupt.as_ref().is_some_and(Interrupt::is_triggered) {
                c.stop_reason = Some(StopReason::Interrupt);
                false
            } else {
                true
            }
        }
        Ok(false) => {
            c.stop_reason = Some(StopReason::Progress);
            false
        }
        Err(payload) => {
            c.panic = Some(panic_message(payload.as_ref()));
            c.stop_reason = Some(StopReason::Panic);
            false
        }
    };
    c.stats.intermediate.calls += 1;
    c.stats.intermediate.time += t0.elapsed();
    if keep_going { TRUE } else { FALSE }
}

//! One segment of a d-q run as a diffsol ODE with a sparse Jacobian: faer's sparse matrix
//! and sparse LU in the BDF, the Jacobian's pattern declared by the model's block structure
//! ([`crate::sparsity::pattern`], checked there against the directional derivative), its
//! values by forward-mode AD compressed by colouring (one Jacobian–vector product per
//! colour).
//!
//! diffsol's closure builder would find the pattern itself by probing each column with a
//! NaN: n Jacobian–vector products and two n × n probe buffers, 2.7 GB at 13 000 states.
//! Declaring it costs nothing.

use diffsol::{
    ConstantOp, FaerSparseMat, JacobianColoring, Matrix, MatrixCommon, NonLinearOp,
    NonLinearOpJacobian, OdeEquations, OdeEquationsRef, Op, ParameterisedOp, UnitCallable, Vector,
};
use diffsol_la::MatrixSparsity;

/// The matrix type of the sparse path.
pub type SparseMat = FaerSparseMat<f64>;
type V = <SparseMat as MatrixCommon>::V;
type C = <SparseMat as MatrixCommon>::C;

/// ẋ = f(x, t) with `f`, its Jacobian–vector product `jv` and the state at the segment's
/// start.
pub struct SegmentEqn<F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    f: F,
    jv: G,
    x0: Vec<f64>,
    p: V,
    sparsity: <SparseMat as Matrix>::Sparsity,
    coloring: JacobianColoring<SparseMat>,
    ctx: C,
}

impl<F, G> SegmentEqn<F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    /// The equations with the Jacobian's nonzeros `pattern` (`pattern[row]` = its columns;
    /// the diagonal must be among them: the BDF's iteration matrix I − hβJ needs it).
    pub fn new(f: F, jv: G, x0: Vec<f64>, pattern: &[Vec<usize>]) -> crate::Result<Self> {
        let n = x0.len();
        let ctx = C::default();
        let mut nz: Vec<(usize, usize)> = pattern
            .iter()
            .enumerate()
            .flat_map(|(r, cols)| cols.iter().map(move |&c| (r, c)))
            .collect();
        nz.sort_unstable_by_key(|&(r, c)| (c, r));
        let sparsity =
            <<SparseMat as Matrix>::Sparsity as MatrixSparsity<SparseMat>>::try_from_indices(
                n,
                n,
                nz.clone(),
            )
            .map_err(|e| crate::Error::Computation(format!("sparse Jacobian pattern: {e}")))?;
        let coloring = JacobianColoring::new(&sparsity, &nz, ctx);
        Ok(Self {
            f,
            jv,
            x0,
            p: V::zeros(0, ctx),
            sparsity,
            coloring,
            ctx,
        })
    }
}

impl<F, G> Op for SegmentEqn<F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    type T = f64;
    type V = V;
    type M = SparseMat;
    type C = C;
    fn nstates(&self) -> usize {
        self.x0.len()
    }
    fn nout(&self) -> usize {
        self.x0.len()
    }
    fn nparams(&self) -> usize {
        0
    }
    fn context(&self) -> &C {
        &self.ctx
    }
}

/// The right-hand side of a [`SegmentEqn`].
pub struct SegmentRhs<'b, F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    eqn: &'b SegmentEqn<F, G>,
}

/// The initial state of a [`SegmentEqn`].
pub struct SegmentInit<'b, F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    eqn: &'b SegmentEqn<F, G>,
}

macro_rules! op_of_eqn {
    ($t:ident) => {
        impl<F, G> Op for $t<'_, F, G>
        where
            F: Fn(&[f64], f64, &mut [f64]),
            G: Fn(&[f64], f64, &[f64], &mut [f64]),
        {
            type T = f64;
            type V = V;
            type M = SparseMat;
            type C = C;
            fn nstates(&self) -> usize {
                self.eqn.nstates()
            }
            fn nout(&self) -> usize {
                self.eqn.nout()
            }
            fn nparams(&self) -> usize {
                0
            }
            fn context(&self) -> &C {
                &self.eqn.ctx
            }
        }
    };
}
op_of_eqn!(SegmentRhs);
op_of_eqn!(SegmentInit);

impl<F, G> NonLinearOp for SegmentRhs<'_, F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    fn call_inplace(&self, x: &V, t: f64, y: &mut V) {
        y.for_each_batch_host([x], |y, [x], _| (self.eqn.f)(x, t, y));
    }
}

impl<F, G> NonLinearOpJacobian for SegmentRhs<'_, F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    fn jac_mul_inplace(&self, x: &V, t: f64, v: &V, y: &mut V) {
        y.for_each_batch_host([x, v], |y, [x, v], _| (self.eqn.jv)(x, t, v, y));
    }
    fn jacobian_inplace(&self, x: &V, t: f64, y: &mut SparseMat) {
        self.eqn.coloring.jacobian_inplace(self, x, t, y);
    }
    fn jacobian_sparsity(&self) -> Option<<SparseMat as Matrix>::Sparsity> {
        Some(self.eqn.sparsity.clone())
    }
}

impl<F, G> ConstantOp for SegmentInit<'_, F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    fn call_inplace(&self, _t: f64, y: &mut V) {
        y.for_each_batch_host([], |y, [], _| y.copy_from_slice(&self.eqn.x0));
    }
}

impl<'b, F, G> OdeEquationsRef<'b> for SegmentEqn<F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    type Rhs = SegmentRhs<'b, F, G>;
    type Init = SegmentInit<'b, F, G>;
    type Mass = ParameterisedOp<'b, UnitCallable<SparseMat>>;
    type Root = ParameterisedOp<'b, UnitCallable<SparseMat>>;
    type Out = ParameterisedOp<'b, UnitCallable<SparseMat>>;
    type Reset = ParameterisedOp<'b, UnitCallable<SparseMat>>;
}

impl<F, G> OdeEquations for SegmentEqn<F, G>
where
    F: Fn(&[f64], f64, &mut [f64]),
    G: Fn(&[f64], f64, &[f64], &mut [f64]),
{
    fn rhs(&self) -> SegmentRhs<'_, F, G> {
        SegmentRhs { eqn: self }
    }
    fn mass(&self) -> Option<<Self as OdeEquationsRef<'_>>::Mass> {
        None
    }
    fn init(&self) -> SegmentInit<'_, F, G> {
        SegmentInit { eqn: self }
    }
    fn set_params(&mut self, p: &V) {
        self.p.copy_from(p);
    }
    fn get_params(&self, p: &mut V) {
        p.copy_from(&self.p);
    }
}

//! Multi-layer perceptrons on one flat parameter vector.

use faer::{MatMut, MatRef};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::activation::Activation;
use crate::dense;
use crate::error::{NnError, Result, check_shape};
use crate::init::Init;

/// The recipe of an [`Mlp`]: layer widths, activations and initialisation — apart from the
/// built network, like `candle-nn`'s configs.
///
/// `sizes = [in, h₁, …, out]`; every hidden layer uses `hidden`, the last `output`.
///
/// ```
/// use nn_lite::{Activation, MlpConfig};
/// let cfg = MlpConfig::new(&[33, 64, 64, 1]).hidden(Activation::Relu);
/// assert_eq!(cfg.param_count()?, 33 * 64 + 64 + 64 * 64 + 64 + 64 + 1);
/// let net = cfg.build(7)?;
/// assert_eq!(net, cfg.build(7)?); // seeded: reproducible
/// # Ok::<(), nn_lite::NnError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Layer widths, input first.
    pub sizes: Vec<usize>,
    /// Activation of the hidden layers (default ReLU).
    pub hidden: Activation,
    /// Activation of the output layer (default identity).
    pub output: Activation,
    /// Initialisation of every layer (default PyTorch's).
    pub init: Init,
    /// Initialisation of the last layer, if different.
    pub output_init: Option<Init>,
}

/// The most parameters a network may have (2²⁸, 2 GiB of `f64`).
pub const MAX_PARAMS: usize = 1 << 28;

impl MlpConfig {
    /// ReLU hidden layers, identity output, PyTorch initialisation.
    pub fn new(sizes: &[usize]) -> Self {
        Self {
            sizes: sizes.to_vec(),
            hidden: Activation::Relu,
            output: Activation::Identity,
            init: Init::PyTorch,
            output_init: None,
        }
    }
    /// Sets the hidden activation.
    pub fn hidden(mut self, a: Activation) -> Self {
        self.hidden = a;
        self
    }
    /// Sets the output activation.
    pub fn output(mut self, a: Activation) -> Self {
        self.output = a;
        self
    }
    /// Sets the initialisation.
    pub fn init(mut self, init: Init) -> Self {
        self.init = init;
        self
    }
    /// Sets a separate initialisation for the last layer.
    pub fn output_init(mut self, init: Init) -> Self {
        self.output_init = Some(init);
        self
    }
    /// At least two widths, all `≥ 1`, at most [`MAX_PARAMS`] parameters, and initialisations
    /// that pass [`Init::validate`]; [`NnError::InvalidConfig`] otherwise.
    pub fn validate(&self) -> Result<()> {
        if self.sizes.len() < 2 {
            return Err(NnError::InvalidConfig {
                what: "number of widths",
                value: self.sizes.len() as f64,
                expected: "at least [in, out]",
            });
        }
        if let Some(&w) = self.sizes.iter().find(|&&w| w == 0) {
            return Err(NnError::InvalidConfig { what: "layer width", value: w as f64, expected: "widths >= 1" });
        }
        // Refuse before allocating: a network too large to hold would abort the process.
        self.param_count()?;
        for init in [Some(self.init), self.output_init].into_iter().flatten() {
            init.validate()?;
        }
        Ok(())
    }
    /// Number of parameters; [`NnError::InvalidConfig`] (`"parameter count"`) when it overflows
    /// `usize` or exceeds [`MAX_PARAMS`].
    pub fn param_count(&self) -> Result<usize> {
        let count = self.sizes.windows(2).try_fold(0usize, |acc, w| {
            w[0].checked_mul(w[1]).and_then(|p| p.checked_add(w[1])).and_then(|p| acc.checked_add(p))
        });
        match count {
            Some(c) if c <= MAX_PARAMS => Ok(c),
            _ => Err(NnError::InvalidConfig {
                what: "parameter count",
                value: self.sizes.iter().map(|&w| w as f64).product(),
                expected: "at most MAX_PARAMS parameters",
            }),
        }
    }
    /// Builds the network from a seed (`ChaCha8Rng::seed_from_u64`).
    pub fn build(&self, seed: u64) -> Result<Mlp> {
        self.build_with_rng(&mut ChaCha8Rng::seed_from_u64(seed))
    }
    /// Builds the network drawing from `rng`.
    pub fn build_with_rng<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Mlp> {
        self.validate()?;
        let mut params = vec![0.0; self.param_count()?];
        let layers = self.sizes.len() - 1;
        let mut offset = 0;
        for l in 0..layers {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let init = if l + 1 == layers { self.output_init.unwrap_or(self.init) } else { self.init };
            let (w, rest) = params[offset..].split_at_mut(i * o);
            init.fill(w, &mut rest[..o], i, o, rng);
            offset += i * o + o;
        }
        Ok(Mlp { sizes: self.sizes.clone(), hidden: self.hidden, output: self.output, params })
    }
}

/// A multi-layer perceptron: `a₀ = x`, `zₗ = aₗ₋₁ Wₗᵀ + bₗ`, `aₗ = σₗ(zₗ)`.
///
/// All parameters live in one flat vector, layer after layer, each layer as `W` (row-major
/// `out × in`) then `b`; [`Gradients`] and the optimiser state use the same layout, so Adam and
/// Polyak averaging are single passes over contiguous memory.
///
/// ```
/// use faer::Mat;
/// use nn_lite::{MlpConfig, Workspace};
/// let net = MlpConfig::new(&[3, 8, 2]).build(0)?;
/// let x = Mat::from_fn(4, 3, |i, j| (i + j) as f64 * 0.1);
/// let mut ws = Workspace::default();
/// let y = net.forward(x.as_ref(), &mut ws)?;
/// assert_eq!((y.nrows(), y.ncols()), (4, 2));
/// // The single-row path gives the same numbers.
/// let row: Vec<f64> = (0..3).map(|j| x[(1, j)]).collect();
/// let y1 = net.forward_row(&row, &mut ws)?.to_vec();
/// let y = net.forward(x.as_ref(), &mut ws)?;
/// assert!((y1[0] - y[(1, 0)]).abs() < 1e-12);
/// # Ok::<(), nn_lite::NnError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    hidden: Activation,
    output: Activation,
    params: Vec<f64>,
}

/// Parameter gradients of an [`Mlp`], in its flat layout.
///
/// ```
/// let net = nn_lite::MlpConfig::new(&[2, 3, 1]).build(0)?;
/// let g = net.zero_grad();
/// assert_eq!(g.as_slice().len(), net.num_params());
/// # Ok::<(), nn_lite::NnError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Gradients {
    data: Vec<f64>,
}

impl Gradients {
    /// Zeros of length `n`.
    pub fn zeros(n: usize) -> Self {
        Self { data: vec![0.0; n] }
    }
    /// Sets every entry to zero.
    pub fn zero(&mut self) {
        self.data.fill(0.0);
    }
    /// The flat values.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }
    /// The flat values, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.data
    }
    /// Euclidean norm.
    pub fn norm(&self) -> f64 {
        self.data.iter().map(|g| g * g).sum::<f64>().sqrt()
    }
}

/// Which part of the first layer's `∂L/∂x` a backward pass computes.
#[derive(Debug, Clone, PartialEq, Eq)]
enum InputGrad {
    All,
    Columns(core::ops::Range<usize>),
    None,
}

/// Buffers of one forward/backward pass: pre-activations, activations, deltas. Sized on first
/// use for a batch size and reused afterwards without allocating.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    batch: usize,
    sizes: Vec<usize>,
    input: Vec<f64>,
    z: Vec<Vec<f64>>,
    a: Vec<Vec<f64>>,
    delta: Vec<f64>,
    delta_prev: Vec<f64>,
    ready: bool,
}

impl Workspace {
    fn prepare(&mut self, sizes: &[usize], batch: usize) {
        if self.sizes != sizes {
            self.sizes.clear();
            self.sizes.extend_from_slice(sizes);
            self.z.resize_with(sizes.len() - 1, Vec::new);
            self.a.resize_with(sizes.len() - 1, Vec::new);
        }
        self.batch = batch;
        self.input.resize(batch * sizes[0], 0.0);
        for l in 0..sizes.len() - 1 {
            self.z[l].resize(batch * sizes[l + 1], 0.0);
            self.a[l].resize(batch * sizes[l + 1], 0.0);
        }
        let widest = sizes.iter().copied().max().unwrap_or(0);
        self.delta.resize(batch * widest, 0.0);
        self.delta_prev.resize(batch * widest, 0.0);
    }

    /// The output of the last forward pass (`B × out`, row-major).
    pub fn output(&self) -> &[f64] {
        self.a.last().map_or(&[], |a| a.as_slice())
    }

    /// The batch size of the last forward pass.
    pub fn batch(&self) -> usize {
        self.batch
    }
}

impl Mlp {
    /// Widths `[in, …, out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }
    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }
    /// Flat parameters.
    pub fn params(&self) -> &[f64] {
        &self.params
    }
    /// Flat parameters, mutable.
    pub fn params_mut(&mut self) -> &mut [f64] {
        &mut self.params
    }
    /// Zero gradients of this network's layout.
    pub fn zero_grad(&self) -> Gradients {
        Gradients::zeros(self.params.len())
    }
    /// Hidden and output activations.
    pub fn activations(&self) -> (Activation, Activation) {
        (self.hidden, self.output)
    }

    fn activation(&self, l: usize) -> Activation {
        if l + 2 == self.sizes.len() { self.output } else { self.hidden }
    }

    /// `(offset of W, in, out)` of layer `l`.
    fn layout(&self, l: usize) -> (usize, usize, usize) {
        let offset = self.sizes.windows(2).take(l).map(|w| w[0] * w[1] + w[1]).sum();
        (offset, self.sizes[l], self.sizes[l + 1])
    }

    /// Number of layers (weight matrices).
    pub fn num_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Layer `l`'s weight `W` (row-major `out × in`: row `r` feeds output unit `r`) and bias `b`,
    /// as slices of the flat parameter vector; `None` past the last layer.
    ///
    /// ```
    /// let net = nn_lite::MlpConfig::new(&[3, 4, 2]).build(0)?;
    /// let (w, b) = net.layer_params(1).unwrap();
    /// assert_eq!((w.len(), b.len()), (2 * 4, 2));
    /// assert!(net.layer_params(2).is_none());
    /// # Ok::<(), nn_lite::NnError>(())
    /// ```
    pub fn layer_params(&self, l: usize) -> Option<(&[f64], &[f64])> {
        (l < self.num_layers()).then(|| {
            let (off, i, o) = self.layout(l);
            self.params[off..off + i * o + o].split_at(i * o)
        })
    }

    /// [`Mlp::layer_params`], mutably.
    pub fn layer_params_mut(&mut self, l: usize) -> Option<(&mut [f64], &mut [f64])> {
        (l < self.num_layers()).then(|| {
            let (off, i, o) = self.layout(l);
            self.params[off..off + i * o + o].split_at_mut(i * o)
        })
    }

    fn layer(&self, l: usize) -> (MatRef<'_, f64>, &[f64]) {
        let (off, i, o) = self.layout(l);
        (MatRef::from_row_major_slice(&self.params[off..off + i * o], o, i), &self.params[off + i * o..off + i * o + o])
    }

    /// Batched forward pass; rows of `x` are samples. Keeps what backward needs in `ws`.
    #[track_caller]
    pub fn forward<'w>(&self, x: MatRef<'_, f64>, ws: &'w mut Workspace) -> Result<MatRef<'w, f64>> {
        check_shape("Mlp::forward input", x.nrows(), x.ncols(), x.nrows(), self.input_dim())?;
        let batch = x.nrows();
        ws.prepare(&self.sizes, batch);
        let d0 = self.input_dim();
        for r in 0..batch {
            for c in 0..d0 {
                ws.input[r * d0 + c] = x[(r, c)];
            }
        }
        for l in 0..self.sizes.len() - 1 {
            let (w, b) = self.layer(l);
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (prev, rest) = ws.a.split_at_mut(l);
            let input = if l == 0 { ws.input.as_slice() } else { prev[l - 1].as_slice() };
            let x_l = MatRef::from_row_major_slice(input, batch, i);
            dense::forward(w, b, x_l, MatMut::from_row_major_slice_mut(&mut ws.z[l], batch, o));
            self.activation(l).apply_into(&ws.z[l], &mut rest[0]);
        }
        ws.ready = true;
        let out = self.output_dim();
        Ok(MatRef::from_row_major_slice(ws.output(), batch, out))
    }

    /// Backward pass for the last [`Mlp::forward`] in `ws`, given `∂L/∂y` (`B × out`).
    ///
    /// Accumulates parameter gradients into `grads` (pass `None` when only `∂L/∂x` is wanted;
    /// that skips the weight products) and returns `∂L/∂x` (`B × in`). For some input columns
    /// only — a critic's `∂Q/∂a` for the actor's loss — see [`Mlp::backward_input_columns`].
    #[track_caller]
    pub fn backward<'w>(
        &self,
        ws: &'w mut Workspace,
        d_out: MatRef<'_, f64>,
        grads: Option<&mut Gradients>,
    ) -> Result<MatRef<'w, f64>> {
        self.backward_impl(ws, d_out, grads, InputGrad::All)?;
        let (batch, d0) = (ws.batch, self.input_dim());
        Ok(MatRef::from_row_major_slice(&ws.delta[..batch * d0], batch, d0))
    }

    /// [`Mlp::backward`] for the parameter gradients only: skips the first layer's `∂L/∂x`
    /// product (one of the `3 L` matrix products), which a network's own update does not need.
    #[track_caller]
    pub fn backward_params(&self, ws: &mut Workspace, d_out: MatRef<'_, f64>, grads: &mut Gradients) -> Result<()> {
        self.backward_impl(ws, d_out, Some(grads), InputGrad::None)
    }

    /// `∂L/∂x` of the input columns `columns` only (`B × columns.len()`), without parameter
    /// gradients: a critic's `∂Q/∂a` for an actor's loss, the action's columns of its input
    /// `[s | a]`. The first layer's product then covers those columns alone (at a critic's
    /// `33 → 64` layer with three action columns, a tenth of it). The same values, bit for bit,
    /// as those columns of [`Mlp::backward`]'s result: faer sums each entry of a product along
    /// the inner dimension in one order whatever the number of columns (tested at the agents'
    /// shapes).
    ///
    /// ```
    /// use faer::MatRef;
    /// use nn_lite::{MlpConfig, Workspace};
    /// let net = MlpConfig::new(&[4, 8, 1]).build(0)?;
    /// let x = [0.1, -0.2, 0.3, 0.4, 0.5, 0.6, -0.7, 0.8];
    /// let ones = [1.0, 1.0];
    /// let mut ws = Workspace::default();
    /// net.forward(MatRef::from_row_major_slice(&x, 2, 4), &mut ws)?;
    /// let all = net.backward(&mut ws, MatRef::from_row_major_slice(&ones, 2, 1), None)?.to_owned();
    /// net.forward(MatRef::from_row_major_slice(&x, 2, 4), &mut ws)?;
    /// let last_two = net.backward_input_columns(&mut ws, MatRef::from_row_major_slice(&ones, 2, 1), 2..4)?;
    /// assert_eq!(last_two, all.subcols(2, 2));
    /// assert!(net.backward_input_columns(&mut ws, MatRef::from_row_major_slice(&ones, 2, 1), 3..5).is_err());
    /// # Ok::<(), nn_lite::NnError>(())
    /// ```
    #[track_caller]
    pub fn backward_input_columns<'w>(
        &self,
        ws: &'w mut Workspace,
        d_out: MatRef<'_, f64>,
        columns: core::ops::Range<usize>,
    ) -> Result<MatRef<'w, f64>> {
        if columns.start > columns.end {
            return Err(NnError::InvalidConfig {
                what: "input columns' start",
                value: columns.start as f64,
                expected: "at most their end",
            });
        }
        if columns.end > self.input_dim() {
            return Err(NnError::InvalidConfig {
                what: "input columns' end",
                value: columns.end as f64,
                expected: "at most the network's input width",
            });
        }
        let width = columns.len();
        self.backward_impl(ws, d_out, None, InputGrad::Columns(columns))?;
        let batch = ws.batch;
        Ok(MatRef::from_row_major_slice(&ws.delta[..batch * width], batch, width))
    }

    fn backward_impl(
        &self,
        ws: &mut Workspace,
        d_out: MatRef<'_, f64>,
        mut grads: Option<&mut Gradients>,
        input_grad: InputGrad,
    ) -> Result<()> {
        if !ws.ready || ws.sizes != self.sizes {
            return Err(NnError::BadState {
                reason: "backward needs a forward pass of this network in the workspace".into(),
            });
        }
        let batch = ws.batch;
        check_shape("Mlp::backward d_output", d_out.nrows(), d_out.ncols(), batch, self.output_dim())?;
        if let Some(g) = grads.as_deref() {
            check_shape("Mlp::backward gradients", g.data.len(), 1, self.params.len(), 1)?;
        }
        let layers = self.sizes.len() - 1;
        let out = self.output_dim();
        // Δ_L = ∂L/∂y ⊙ σ'(z_L)
        for r in 0..batch {
            for c in 0..out {
                ws.delta[r * out + c] = d_out[(r, c)];
            }
        }
        self.activation(layers - 1).backward_into(&ws.z[layers - 1], &ws.a[layers - 1], &mut ws.delta[..batch * out]);
        for l in (0..layers).rev() {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (w, _) = self.layer(l);
            let input = if l == 0 { ws.input.as_slice() } else { ws.a[l - 1].as_slice() };
            let x_l = MatRef::from_row_major_slice(input, batch, i);
            let delta = MatRef::from_row_major_slice(&ws.delta[..batch * o], batch, o);
            let g = grads.as_deref_mut().map(|g| {
                let (off, _, _) = self.layout(l);
                let (gw, gb) = g.data[off..off + i * o + o].split_at_mut(i * o);
                (MatMut::from_row_major_slice_mut(gw, o, i), gb)
            });
            // The first layer's `∂L/∂x`: all of it, some columns (`W`'s columns), or none.
            let (w_dx, dx_cols) = match (&input_grad, l) {
                (InputGrad::Columns(c), 0) => (w.subcols(c.start, c.len()), c.len()),
                _ => (w, i),
            };
            let dx = (l > 0 || input_grad != InputGrad::None)
                .then(|| MatMut::from_row_major_slice_mut(&mut ws.delta_prev[..batch * dx_cols], batch, dx_cols));
            dense::backward(w_dx, x_l, delta, g, dx);
            if l > 0 {
                // Δ_{l−1} = (Δ_l W_l) ⊙ σ'(z_{l−1})
                self.activation(l - 1).backward_into(&ws.z[l - 1], &ws.a[l - 1], &mut ws.delta_prev[..batch * i]);
            }
            core::mem::swap(&mut ws.delta, &mut ws.delta_prev);
        }
        Ok(())
    }

    /// Forward pass of one sample (acting); uses `ws` as scratch and returns the output row.
    pub fn forward_row<'w>(&self, x: &[f64], ws: &'w mut Workspace) -> Result<&'w [f64]> {
        let view = MatRef::from_row_major_slice(x, 1, x.len());
        self.forward(view, ws)?;
        Ok(ws.output())
    }

    /// Copies `other`'s parameters into `self` (same shapes).
    pub fn copy_from(&mut self, other: &Mlp) -> Result<()> {
        check_shape("Mlp::copy_from", other.params.len(), 1, self.params.len(), 1)?;
        self.params.copy_from_slice(&other.params);
        Ok(())
    }

    /// Polyak averaging `θ' ← (1 − τ) θ' + τ θ` of `self` (the target) toward `online`.
    ///
    /// `τ ∈ [0, 1]`; Stable-Baselines3 and Table II's "ρ = 0.006" are this `τ`.
    ///
    /// ```
    /// let online = nn_lite::MlpConfig::new(&[2, 2]).build(1)?;
    /// let mut target = nn_lite::MlpConfig::new(&[2, 2]).build(2)?;
    /// target.polyak_from(&online, 1.0)?;
    /// assert_eq!(target, online);
    /// # Ok::<(), nn_lite::NnError>(())
    /// ```
    pub fn polyak_from(&mut self, online: &Mlp, tau: f64) -> Result<()> {
        check_shape("Mlp::polyak_from", online.params.len(), 1, self.params.len(), 1)?;
        crate::polyak_update(&mut self.params, &online.params, tau)
    }

    /// `Err(NonFinite)` at the first NaN or infinite parameter.
    pub fn check_finite(&self) -> Result<()> {
        match self.params.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(index) => Err(NnError::NonFinite { context: "network parameters", index, value: self.params[index] }),
        }
    }

    /// A versioned, serialisable snapshot.
    pub fn state(&self) -> MlpState {
        MlpState {
            format: MlpState::FORMAT.into(),
            version: MlpState::VERSION,
            sizes: self.sizes.clone(),
            hidden: self.hidden,
            output: self.output,
            params: self.params.clone(),
        }
    }

    /// Rebuilds a network from a snapshot, checking format, version, shapes and values.
    ///
    /// ```
    /// let net = nn_lite::MlpConfig::new(&[3, 4, 1]).build(0)?;
    /// let back = nn_lite::Mlp::from_state(net.state())?;
    /// assert_eq!(back, net);
    /// let mut bad = net.state();
    /// bad.params.pop();
    /// assert!(nn_lite::Mlp::from_state(bad).is_err());
    /// # Ok::<(), nn_lite::NnError>(())
    /// ```
    pub fn from_state(state: MlpState) -> Result<Self> {
        if state.format != MlpState::FORMAT || state.version != MlpState::VERSION {
            return Err(NnError::BadState {
                reason: format!(
                    "format {:?} version {} (expected {:?} version {})",
                    state.format,
                    state.version,
                    MlpState::FORMAT,
                    MlpState::VERSION
                ),
            });
        }
        let cfg = MlpConfig::new(&state.sizes);
        cfg.validate().map_err(|e| NnError::BadState { reason: e.to_string() })?;
        let expected = cfg.param_count().map_err(|e| NnError::BadState { reason: e.to_string() })?;
        if state.params.len() != expected {
            return Err(NnError::BadState {
                reason: format!("{} parameters for sizes {:?}, expected {expected}", state.params.len(), state.sizes),
            });
        }
        let net = Self { sizes: state.sizes, hidden: state.hidden, output: state.output, params: state.params };
        net.check_finite().map_err(|e| NnError::BadState { reason: e.to_string() })?;
        Ok(net)
    }
}

/// The serialised form of an [`Mlp`].
///
/// Any serde format works; reloading is bit-exact when the format stores `f64` exactly
/// (bincode, CBOR, or `serde_json` with its `float_roundtrip` feature — this workspace enables it;
/// without it serde_json may parse a value one ulp off).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpState {
    /// Always `"nn-lite/mlp"`.
    pub format: String,
    /// Format version.
    pub version: u32,
    /// Layer widths.
    pub sizes: Vec<usize>,
    /// Hidden activation.
    pub hidden: Activation,
    /// Output activation.
    pub output: Activation,
    /// Flat parameters.
    pub params: Vec<f64>,
}

impl MlpState {
    /// The format tag.
    pub const FORMAT: &'static str = "nn-lite/mlp";
    /// The current version.
    pub const VERSION: u32 = 1;
}

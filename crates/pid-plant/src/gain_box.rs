//! Boxes of ideal-form PID gains `[Kp, τI, τD]`, and the one place the `τI` floor lives.

use serde::{Deserialize, Serialize};

use crate::error::{PlantError, Result};
use crate::gains::Gains;

/// The default floor applied to `τI` (seconds): a box whose `τI` range starts at 0 would otherwise
/// ask for a controller that divides by zero. A box whose `τI` range ends below a hundred times
/// this gets a hundredth of its `τI` maximum instead, so that the floor stays inside the box
/// (see [`GainBox::new`]).
pub const DEFAULT_TI_FLOOR: f64 = 0.01;

/// A box over the ideal-form gains `[Kp, τI, τD]` (τI and τD in seconds): the search space of every
/// tuner in the workspace, and the paper's action space.
///
/// The box also owns the **τI floor**: [`GainBox::gains`] clamps a point into the box and raises
/// `τI` to the floor, so the grid search, Nelder–Mead, the RL environment and every report turn
/// the same point into the same controller.
///
/// ```
/// let b = pid_plant::GainBox::new([0.0, 0.0, 0.0], [15.0, 15.0, 10.0])?;
/// assert!(b.contains([1.0, 2.0, 3.0]));
/// assert_eq!(b.clamp([20.0, -1.0, 5.0]), [15.0, 0.0, 5.0]);
/// let g = b.gains([20.0, 0.0, 5.0])?;                 // clamped, τI raised to the floor
/// assert_eq!(g.to_array(), [15.0, 0.01, 5.0]);
/// assert!(pid_plant::GainBox::new([1.0, 0.0, 0.0], [0.0, 1.0, 1.0]).is_err());
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GainBoxRepr", into = "GainBoxRepr")]
pub struct GainBox {
    lo: [f64; 3],
    hi: [f64; 3],
    ti_floor: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GainBoxRepr {
    low: [f64; 3],
    high: [f64; 3],
    /// Absent: [`GainBox::new`]'s floor.
    #[serde(default)]
    ti_floor: Option<f64>,
}

impl TryFrom<GainBoxRepr> for GainBox {
    type Error = PlantError;
    fn try_from(r: GainBoxRepr) -> Result<Self> {
        let b = GainBox::new(r.low, r.high)?;
        match r.ti_floor {
            Some(floor) => b.with_ti_floor(floor),
            None => Ok(b),
        }
    }
}

impl From<GainBox> for GainBoxRepr {
    fn from(b: GainBox) -> Self {
        GainBoxRepr { low: b.lo, high: b.hi, ti_floor: Some(b.ti_floor) }
    }
}

impl GainBox {
    /// A box with `0 ≤ low[i] ≤ high[i] ≤` [`crate::MAX_GAIN`] whose every point is a
    /// controller (its largest `Kp τD` and `Kp/τI` within `MAX_GAIN` too; gains are non-negative:
    /// a direct-acting loop)
    /// and the τI floor [`DEFAULT_TI_FLOOR`], or a hundredth of the `τI` maximum where that is
    /// lower (a box whose `τI` maximum is below 1 s, for a fast plant, keeps its points' `τI` in
    /// the box).
    ///
    /// ```
    /// use pid_plant::GainBox;
    /// assert_eq!(GainBox::new([0.0; 3], [15.0, 15.0, 10.0])?.ti_floor(), 0.01);
    /// let fast = GainBox::new([0.0; 3], [2.0, 0.002, 0.001])?;
    /// assert_eq!(fast.ti_floor(), 0.002 / 100.0);
    /// assert!(fast.contains(fast.gains([1.0, 0.0, 0.0])?.to_array()));
    /// # Ok::<(), pid_plant::PlantError>(())
    /// ```
    pub fn new(low: [f64; 3], high: [f64; 3]) -> Result<Self> {
        let (lo, hi) = (low, high);
        for dim in 0..3 {
            if !(lo[dim].is_finite() && hi[dim] <= crate::MAX_GAIN && 0.0 <= lo[dim] && lo[dim] <= hi[dim]) {
                return Err(PlantError::InvalidGainBox { dim, lo: lo[dim], hi: hi[dim] });
            }
        }
        let ti_floor = if hi[1] > 0.0 { DEFAULT_TI_FLOOR.min(hi[1] / 100.0) } else { DEFAULT_TI_FLOOR };
        Self { lo, hi, ti_floor }.checked()
    }

    /// Every point of the box must be a controller: its largest derived gains, `Kp_max τD_max`
    /// and `Kp_max / max(τI_min, floor)`, at most [`crate::MAX_GAIN`].
    fn checked(self) -> Result<Self> {
        let kd = self.hi[0] * self.hi[2];
        let ki = self.hi[0] / self.lo[1].max(self.ti_floor);
        if !(kd <= crate::MAX_GAIN && ki <= crate::MAX_GAIN) {
            return Err(PlantError::InvalidParameter {
                name: "gain box",
                value: if kd <= crate::MAX_GAIN { ki } else { kd },
                expected: "a box whose largest Kp*τD and Kp/τI are at most MAX_GAIN (1e12)",
            });
        }
        Ok(self)
    }

    /// The same box with another τI floor (finite, `> 0`, seconds, and at most the box's `τI`
    /// maximum where that is above 0, so that the box's points stay in the box).
    pub fn with_ti_floor(mut self, floor: f64) -> Result<Self> {
        if !(floor.is_finite() && floor > 0.0) {
            return Err(PlantError::InvalidParameter {
                name: "ti_floor",
                value: floor,
                expected: "a finite floor > 0",
            });
        }
        if self.hi[1] > 0.0 && floor > self.hi[1] {
            return Err(PlantError::InvalidParameter {
                name: "ti_floor",
                value: floor,
                expected: "a floor at most the box's τI maximum",
            });
        }
        self.ti_floor = floor;
        self.checked()
    }

    /// Lower corner `[Kp, τI, τD]`.
    pub fn low(&self) -> [f64; 3] {
        self.lo
    }
    /// Upper corner `[Kp, τI, τD]`.
    pub fn high(&self) -> [f64; 3] {
        self.hi
    }
    /// The τI floor (seconds).
    pub fn ti_floor(&self) -> f64 {
        self.ti_floor
    }
    /// The centre of the box.
    pub fn centre(&self) -> [f64; 3] {
        core::array::from_fn(|i| 0.5 * (self.lo[i] + self.hi[i]))
    }
    /// `true` if `g` lies in the box (bounds included).
    pub fn contains(&self, g: [f64; 3]) -> bool {
        (0..3).all(|i| g[i] >= self.lo[i] && g[i] <= self.hi[i])
    }
    /// Projects `g` onto the box (a NaN coordinate stays NaN).
    pub fn clamp(&self, g: [f64; 3]) -> [f64; 3] {
        core::array::from_fn(|i| g[i].clamp(self.lo[i], self.hi[i]))
    }

    /// The controller a point of the box stands for: `g` projected onto the box, `τI` raised to
    /// the floor. A NaN or infinite coordinate is an error ([`PlantError::InvalidGain`]), never
    /// silently replaced.
    pub fn gains(&self, g: [f64; 3]) -> Result<Gains> {
        const NAMES: [&str; 3] = ["kp", "ti", "td"];
        if let Some(i) = (0..3).find(|&i| !g[i].is_finite()) {
            return Err(PlantError::InvalidGain { name: NAMES[i], value: g[i] });
        }
        let c = self.clamp(g);
        Gains::new(c[0], c[1].max(self.ti_floor), c[2])
    }
}

//! Boxes of PID gains `[Kp, τI, τD]`.

use serde::{Deserialize, Serialize};

use crate::error::{PlantError, Result};

/// A per-dimension box over the ideal-form gains `[Kp, τI, τD]` (the paper's action space).
///
/// ```
/// let b = pid_plant::GainBox::new([0.0, 0.0, 0.0], [15.0, 15.0, 10.0])?;
/// assert!(b.contains([1.0, 2.0, 3.0]));
/// assert_eq!(b.clamp([20.0, -1.0, 5.0]), [15.0, 0.0, 5.0]);
/// assert!(pid_plant::GainBox::new([1.0, 0.0, 0.0], [0.0, 1.0, 1.0]).is_err());
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GainBox {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl GainBox {
    /// A box with finite `lo[i] ≤ hi[i]`.
    pub fn new(lo: [f64; 3], hi: [f64; 3]) -> Result<Self> {
        for dim in 0..3 {
            if !(lo[dim].is_finite() && hi[dim].is_finite() && lo[dim] <= hi[dim]) {
                return Err(PlantError::InvalidGainBox { dim, lo: lo[dim], hi: hi[dim] });
            }
        }
        Ok(Self { lo, hi })
    }
    /// Lower corner.
    pub fn lo(&self) -> [f64; 3] {
        self.lo
    }
    /// Upper corner.
    pub fn hi(&self) -> [f64; 3] {
        self.hi
    }
    /// The centre of the box.
    pub fn centre(&self) -> [f64; 3] {
        core::array::from_fn(|i| 0.5 * (self.lo[i] + self.hi[i]))
    }
    /// `true` if `g` lies in the box (bounds included).
    pub fn contains(&self, g: [f64; 3]) -> bool {
        (0..3).all(|i| g[i] >= self.lo[i] && g[i] <= self.hi[i])
    }
    /// Projects `g` onto the box.
    pub fn clamp(&self, g: [f64; 3]) -> [f64; 3] {
        core::array::from_fn(|i| g[i].clamp(self.lo[i], self.hi[i]))
    }
}

//! An integer-sample delay line.

use crate::error::{PlantError, Result};

/// A ring buffer that delays a signal by exactly `d` samples, starting from zeros.
///
/// `shift(u_n)` stores `u_n` and returns `u_{n−d}` (0 for `n < d`); with `d = 0` it returns its
/// input. [`DeadTime::peek`] shows `u_{n−d}` before `u_n` is known, which a plant with
/// feedthrough needs to compute `y_n`.
///
/// ```
/// let mut line = pid_plant::DeadTime::new(2)?;
/// assert_eq!(line.shift(1.0), 0.0);
/// assert_eq!(line.shift(2.0), 0.0);
/// assert_eq!(line.shift(3.0), 1.0);
/// assert_eq!(line.peek(), 2.0);
/// assert!(pid_plant::DeadTime::new(pid_plant::MAX_DELAY_SAMPLES + 1).is_err());
/// # Ok::<(), pid_plant::PlantError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DeadTime {
    buf: Vec<f64>,
    head: usize,
}

impl DeadTime {
    /// A delay of `d` samples, at rest; above [`MAX_DELAY_SAMPLES`](crate::MAX_DELAY_SAMPLES)
    /// it is [`PlantError::TooLarge`] (before anything is allocated). `Default` is no delay.
    pub fn new(d: usize) -> Result<Self> {
        if d > crate::MAX_DELAY_SAMPLES {
            return Err(PlantError::TooLarge {
                what: "delay (samples)",
                value: d as f64,
                max: crate::MAX_DELAY_SAMPLES,
            });
        }
        Ok(Self { buf: vec![0.0; d], head: 0 })
    }

    /// The delay `d` in samples.
    pub fn delay(&self) -> usize {
        self.buf.len()
    }

    /// The value that the next [`DeadTime::shift`] returns (for `d = 0`: nothing is stored, 0).
    #[inline]
    pub fn peek(&self) -> f64 {
        self.buf.get(self.head).copied().unwrap_or(0.0)
    }

    /// Pushes `u_n` and returns `u_{n−d}`.
    #[inline]
    pub fn shift(&mut self, u: f64) -> f64 {
        match self.buf.get_mut(self.head) {
            None => u,
            Some(slot) => {
                let out = core::mem::replace(slot, u);
                self.head += 1;
                if self.head == self.buf.len() {
                    self.head = 0;
                }
                out
            }
        }
    }

    /// Back to rest (all zeros), keeping the allocation. Also resizes to a new delay.
    pub fn reset(&mut self, d: usize) {
        self.buf.clear();
        self.buf.resize(d, 0.0);
        self.head = 0;
    }
}

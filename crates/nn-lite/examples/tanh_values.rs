//! Prints `x, nn_lite::tanh(x), libm's tanh(x)` for 300 000 points, one triple a line, for
//! `docs/scripts/tanh_accuracy.py` to compare with a 120-bit reference:
//!
//! ```text
//! cargo run --release -p nn-lite --example tanh_values | python3 docs/scripts/tanh_accuracy.py
//! ```
//!
//! The points: a third uniform on `[−25, 25]`, a third on `[−1.2, 1.2]` (where the polynomial's
//! error is largest), a third with random mantissas over the decades `2⁻⁵⁰ … 2⁹`; a fixed
//! xorshift stream, so every run prints the same points.

use std::io::{BufWriter, Write};

fn main() -> std::io::Result<()> {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    // A uniform draw on [0, 1) from the top 53 bits.
    let mut unit = move || (next() >> 11) as f64 / (1u64 << 53) as f64;
    let mut out = BufWriter::new(std::io::stdout().lock());
    for i in 0..300_000 {
        let x = match i % 3 {
            0 => -25.0 + 50.0 * unit(),
            1 => -1.2 + 2.4 * unit(),
            _ => {
                let decade = (unit() * 60.0) as i32 - 50;
                let sign = if unit() < 0.5 { -1.0 } else { 1.0 };
                sign * (1.0 + unit()) * 2f64.powi(decade)
            }
        };
        // `{:e}` prints the shortest decimal that reads back as the same double.
        writeln!(out, "{x:e} {:e} {:e}", nn_lite::tanh(x), x.tanh())?;
    }
    out.flush()
}

//! `--tf "NUM/DEN"`: polynomials in `s` as people write them.
//!
//! ```text
//! top    := expr ( '/' expr )?
//! expr   := term ( ('+' | '-') term )*
//! term   := unary ( '*'? unary )*          implicit multiplication: 2(15s+1), 5s^2
//! unary  := '-' unary | power
//! power  := atom ( '^' integer )?
//! atom   := number | 's' | '(' expr ')'
//! ```

use core::fmt;

/// Where and why a `--tf` failed to parse (`column` counts characters from 1).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ParseError {
    /// 1-based character position.
    pub(crate) column: usize,
    /// What was expected or wrong.
    pub(crate) message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at column {}: {}", self.column, self.message)
    }
}

/// A polynomial in `s`, ascending powers.
type Poly = Vec<f64>;

fn mul(a: &Poly, b: &Poly) -> Poly {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn add(a: &Poly, b: &Poly, sign: f64) -> Poly {
    (0..a.len().max(b.len())).map(|i| a.get(i).unwrap_or(&0.0) + sign * b.get(i).unwrap_or(&0.0)).collect()
}

struct Parser<'a> {
    chars: Vec<char>,
    pos: usize,
    depth: usize,
    _text: &'a str,
}

/// What an `e` where a factor should be means.
const DEAD_TIME: &str = "a dead time e^(-θs) goes in --delay θ (seconds), not in --tf";

/// The deepest nesting and the highest degree a plant may be written with.
const MAX_DEPTH: usize = 64;
const MAX_DEGREE: usize = 64;

fn checked(p: Poly, at: usize) -> Result<Poly, ParseError> {
    if p.len() > MAX_DEGREE + 1 {
        return Err(ParseError { column: at + 1, message: format!("degree {} is above {MAX_DEGREE}", p.len() - 1) });
    }
    Ok(p)
}

impl Parser<'_> {
    fn err<T>(&self, message: impl Into<String>) -> Result<T, ParseError> {
        Err(ParseError { column: self.pos + 1, message: message.into() })
    }
    fn skip_ws(&mut self) {
        while self.chars.get(self.pos).is_some_and(|c| c.is_whitespace()) {
            self.pos += 1;
        }
    }
    fn peek(&mut self) -> Option<char> {
        self.skip_ws();
        self.chars.get(self.pos).copied()
    }
    fn expr(&mut self) -> Result<Poly, ParseError> {
        let mut p = self.term()?;
        while let Some(c @ ('+' | '-')) = self.peek() {
            self.pos += 1;
            let q = self.term()?;
            p = add(&p, &q, if c == '+' { 1.0 } else { -1.0 });
        }
        Ok(p)
    }
    fn term(&mut self) -> Result<Poly, ParseError> {
        let mut p = self.unary()?;
        loop {
            match self.peek() {
                Some('*') => {
                    self.pos += 1;
                    p = checked(mul(&p, &self.unary()?), self.pos)?;
                }
                Some(c) if c == '(' || c == 's' || c.is_ascii_digit() || c == '.' => {
                    p = checked(mul(&p, &self.unary()?), self.pos)?;
                }
                _ => return Ok(p),
            }
        }
    }
    fn unary(&mut self) -> Result<Poly, ParseError> {
        let mut negate = false;
        while self.peek() == Some('-') {
            self.pos += 1;
            negate = !negate;
        }
        let p = self.power()?;
        Ok(if negate { p.iter().map(|c| -c).collect() } else { p })
    }
    fn power(&mut self) -> Result<Poly, ParseError> {
        let base = self.atom()?;
        if self.peek() != Some('^') {
            return Ok(base);
        }
        self.pos += 1;
        self.skip_ws();
        let start = self.pos;
        while self.chars.get(self.pos).is_some_and(|c| c.is_ascii_digit()) {
            self.pos += 1;
        }
        let digits: String = self.chars[start..self.pos].iter().collect();
        let Ok(k) = digits.parse::<u32>() else {
            self.pos = start;
            return self.err("expected a whole-number power after '^' (e.g. (s+1)^3)");
        };
        if matches!(self.chars.get(self.pos), Some('.' | 'e' | 'E')) {
            self.pos = start;
            return self.err("a whole-number power only (a fractional power is no rational transfer function)");
        }
        // `(s+1)^2 .5` or `(s+1)^2 3`: a number after a power reads as part of the power.
        if self.peek().is_some_and(|c| c.is_ascii_digit() || c == '.') {
            return self.err("a number right after a power: write the constant first, 0.5(s+1)^2, or with '*'");
        }
        if (base.len() - 1).saturating_mul(k as usize) > MAX_DEGREE {
            self.pos = start;
            return self.err(format!("the power makes a degree above {MAX_DEGREE}"));
        }
        Ok((0..k).fold(vec![1.0], |acc, _| mul(&acc, &base)))
    }
    fn atom(&mut self) -> Result<Poly, ParseError> {
        match self.peek() {
            Some('s') => {
                self.pos += 1;
                Ok(vec![0.0, 1.0])
            }
            Some('(') => {
                if self.depth >= MAX_DEPTH {
                    return self.err(format!("parentheses nested deeper than {MAX_DEPTH}"));
                }
                self.pos += 1;
                self.depth += 1;
                let p = self.expr()?;
                self.depth -= 1;
                if self.peek() != Some(')') {
                    return self.err("expected ')'");
                }
                self.pos += 1;
                Ok(p)
            }
            Some(c) if c.is_ascii_digit() || c == '.' => {
                let start = self.pos;
                while self.chars.get(self.pos).is_some_and(|c| c.is_ascii_digit() || *c == '.') {
                    self.pos += 1;
                }
                // An exponent: 1e-3, 2.5E4.
                if matches!(self.chars.get(self.pos), Some('e' | 'E'))
                    && self.chars.get(self.pos + 1).is_some_and(|c| c.is_ascii_digit() || *c == '-' || *c == '+')
                {
                    self.pos += 2;
                    while self.chars.get(self.pos).is_some_and(|c| c.is_ascii_digit()) {
                        self.pos += 1;
                    }
                }
                let text: String = self.chars[start..self.pos].iter().collect();
                match text.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(vec![v]),
                    _ => {
                        self.pos = start;
                        self.err(format!("{text:?} is not a number"))
                    }
                }
            }
            Some('e') => self.err(DEAD_TIME),
            Some(c) => self.err(format!("unexpected {c:?}: expected a number, 's' or '('")),
            None => self.err("unexpected end: expected a number, 's' or '('"),
        }
    }
}

/// Parses `"NUM/DEN"` (or a polynomial alone, over 1) into coefficient lists in descending powers.
pub(crate) fn parse(text: &str) -> Result<(Vec<f64>, Vec<f64>), ParseError> {
    let mut p = Parser { chars: text.chars().collect(), pos: 0, depth: 0, _text: text };
    let num = p.expr()?;
    let den = if p.peek() == Some('/') {
        p.pos += 1;
        p.expr()?
    } else {
        vec![1.0]
    };
    match p.peek() {
        Some('e') => return p.err(DEAD_TIME),
        Some(c) => return p.err(format!("unexpected {c:?} after the transfer function")),
        None => {}
    }
    let descending = |mut v: Vec<f64>| {
        while v.len() > 1 && v.last() == Some(&0.0) {
            v.pop();
        }
        v.reverse();
        v
    };
    Ok((descending(num), descending(den)))
}

/// A polynomial (coefficients in descending powers of `s`) as the grammar writes it:
/// `[25, 10, 1]` is `25s^2+10s+1`.
pub(crate) fn poly_text(coefficients: &[f64]) -> String {
    let n = coefficients.len();
    let mut out = String::new();
    for (k, &c) in coefficients.iter().enumerate().filter(|(_, c)| **c != 0.0) {
        let power = n - 1 - k;
        let sign = if c < 0.0 {
            "-"
        } else if out.is_empty() {
            ""
        } else {
            "+"
        };
        let size = c.abs();
        let coefficient = if size == 1.0 && power > 0 { String::new() } else { format!("{size}") };
        let variable = match power {
            0 => String::new(),
            1 => "s".into(),
            p => format!("s^{p}"),
        };
        out += &format!("{sign}{coefficient}{variable}");
    }
    if out.is_empty() { "0".into() } else { out }
}

/// Whether `"NUM/DEN"` has a sum outside parentheses on either side of its `/` (`"1/s+1"`,
/// `"s+1/s+2"`): the grammar divides the whole of one side by the whole of the other, which is
/// not how such a text reads as arithmetic. The parse stands; the caller warns.
pub(crate) fn bare_sum_beside_slash(text: &str) -> bool {
    let chars: Vec<char> = text.chars().filter(|c| !c.is_whitespace()).collect();
    let mut depth = 0i32;
    let Some(slash) = chars.iter().position(|&c| {
        depth += i32::from(c == '(') - i32::from(c == ')');
        c == '/' && depth == 0
    }) else {
        return false;
    };
    let bare_sum = |side: &[char]| {
        let mut depth = 0i32;
        side.iter().enumerate().any(|(k, &c)| {
            depth += i32::from(c == '(') - i32::from(c == ')');
            // A sign after the first character, outside parentheses, that is no exponent's.
            let exponent = k >= 2 && matches!(side[k - 1], 'e' | 'E') && side[k - 2].is_ascii_digit();
            matches!(c, '+' | '-') && depth == 0 && k > 0 && !exponent
        })
    };
    bare_sum(&chars[..slash]) || bare_sum(&chars[slash + 1..])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_polynomial_prints_as_the_grammar_reads_it() {
        for t in ["25s^2+10s+1", "-0.5s+1", "s^3-2s", "3", "-s^2+s-1"] {
            let (n, _) = parse(t).unwrap();
            assert_eq!(poly_text(&n), t);
            assert_eq!(parse(&poly_text(&n)).unwrap().0, n);
        }
    }

    #[test]
    fn a_sum_outside_parentheses_beside_the_slash_is_flagged() {
        for t in ["1/s+1", "s+1/s+2", "2 - s/(s+1)", "1/2s-1"] {
            assert!(bare_sum_beside_slash(t), "{t}");
        }
        for t in ["1/(s+1)", "(1-0.5s)/(s+1)^3", "0.3/(25s^2+10s+1)", "1e-3/(s+1)", "-2/(s+1)", "s+1", "2.5e+3/(s+1)"] {
            assert!(!bare_sum_beside_slash(t), "{t}");
        }
    }

    #[test]
    fn the_issues_examples_parse_to_their_expansions() {
        assert_eq!(parse("0.3/(25s^2+10s+1)").unwrap(), (vec![0.3], vec![25.0, 10.0, 1.0]));
        assert_eq!(parse("(1-0.5s)/(s+1)^3").unwrap(), (vec![-0.5, 1.0], vec![1.0, 3.0, 3.0, 1.0]));
        // 2(15s+1)/((20s+1)(s+1)(0.1s+1)^2)
        let (n, d) = parse("2(15s+1)/((20s+1)(s+1)(0.1s+1)^2)").unwrap();
        assert_eq!(n, vec![30.0, 2.0]);
        let expect = [0.2, 4.21, 24.21, 21.2, 1.0];
        assert!(d.iter().zip(expect).all(|(a, b)| (a - b).abs() < 1e-12), "{d:?}");
        assert_eq!(parse("0.2/(s(5s+1))").unwrap(), (vec![0.2], vec![5.0, 1.0, 0.0]));
        assert_eq!(parse(" 1e-1 / ( 2 * s + 1 ) ").unwrap(), (vec![0.1], vec![2.0, 1.0]));
    }

    #[test]
    fn errors_say_where() {
        let e = parse("1/(s+1").unwrap_err();
        assert_eq!(e.column, 7);
        assert!(e.message.contains("')'"));
        assert_eq!(parse("1/(s+x)").unwrap_err().column, 6);
        assert_eq!(parse("1/(s+1)^").unwrap_err().column, 9);
        assert_eq!(parse("1/s)").unwrap_err().column, 4);
        assert!(parse("").is_err());
        // Bounded: no hour-long expansion, no stack overflow.
        assert!(parse("1/((((s+1)^64)^64)^64)^64").unwrap_err().message.contains("degree"));
        assert!(parse(&format!("1/{}s{}", "(".repeat(100), ")".repeat(100))).unwrap_err().message.contains("nested"));
        assert_eq!(parse(&format!("{}1", "-".repeat(100_001))).unwrap().0, vec![-1.0]);
        // `^1.5` once read as `^1` times 0.5 (a gain of 2 for 1/(s+1)^1.5).
        for text in ["1/(s+1)^1.5", "1/(s+1)^2.5", "(s+1)^1./s", "1/(s+1)^1e1"] {
            let e = parse(text).unwrap_err();
            assert!(e.message.contains("whole-number"), "{text}: {e}");
        }
        for text in ["1/(s+1)^2 .5", "1/(s+1)^2 3", "1/(s+1)^2 0.5s"] {
            assert!(parse(text).unwrap_err().message.contains("constant first"), "{text}");
        }
        assert_eq!(parse("1/(s+1)^2*0.5").unwrap(), (vec![1.0], vec![0.5, 1.0, 0.5]));
        assert_eq!(parse("1/(s+1)^2(2s+1)").unwrap().1, vec![2.0, 5.0, 4.0, 1.0]);
        assert!(parse("e^(-10s)/(s+1)").unwrap_err().message.contains("--delay"));
        assert!(parse("1/(s+1)e^(-2s)").unwrap_err().message.contains("--delay"));
    }
}

#[cfg(test)]
mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// A product of factors `(a s + b)^k` and a constant, written out, parses to its expansion.
        #[test]
        fn products_of_factors_parse_to_their_expanded_coefficients(
            c in 0.1f64..10.0,
            factors in proptest::collection::vec((0.1f64..10.0, 0.1f64..10.0, 1u32..4), 1..4),
        ) {
            let mut text = format!("{c}");
            let mut expect = vec![c];
            for &(a, b, k) in &factors {
                text.push_str(&format!("({a}s+{b})^{k}"));
                for _ in 0..k {
                    expect = mul(&expect, &vec![b, a]);
                }
            }
            let (num, den) = parse(&format!("1/{text}")).unwrap();
            prop_assert_eq!(num, vec![1.0]);
            expect.reverse();
            prop_assert_eq!(den.len(), expect.len());
            for (x, y) in den.iter().zip(&expect) {
                prop_assert!((x - y).abs() <= 1e-9 * y.abs().max(1.0), "{} vs {}", x, y);
            }
        }
    }
}

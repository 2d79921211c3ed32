//! The replay CSV format: one row per sample, `t` in seconds, then each
//! sensor's reading.
//!
//! ```text
//! t,f1x,f1y,f1z,f2x,f2y,f2z,f3x,f3y,f3z      three-axis sensors (any N >= 3)
//! t,fx,fy,fz,mx,my,mz                        one six-axis sensor
//! ```
//!
//! A reading is the load the shell puts on the sensor, in the sensor's own
//! frame (the armor frame for the default, aligned sensors), N or N m.
//! Rows come at a steady rate; time must never go backwards. Every error
//! names its line.

use std::io::{BufRead, Write};

/// What is wrong with a trace, and where.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error("line {line}: {message}")]
    Malformed { line: usize, message: String },
    #[error("reading the trace: {0}")]
    Io(#[from] std::io::Error),
}

/// The header line (without newline) for `channels` reading columns.
pub fn header(channels: usize, six_axis: bool) -> String {
    let mut h = String::from("t");
    if six_axis {
        h.push_str(",fx,fy,fz,mx,my,mz");
    } else {
        for i in 1..=channels / 3 {
            for axis in ["x", "y", "z"] {
                h.push_str(&format!(",f{i}{axis}"));
            }
        }
    }
    h
}

/// A number of a trace. Rows are plain decimals (`-0.717590`): those with
/// at most 15 digits are read exactly by one correctly rounded division of
/// two exact doubles (Clinger's fast path), about three times faster than
/// the general parser, which takes everything else (exponents, long
/// mantissas). Float parsing is most of the cost of `replay`.
pub fn parse_f64(b: &[u8]) -> Option<f64> {
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let (negative, digits) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        Some(b'+') => (false, &b[1..]),
        _ => (false, b),
    };
    let mut mantissa: u64 = 0;
    let mut count = 0usize;
    let mut decimals: Option<usize> = None;
    let mut plain = digits.len() <= 17;
    if plain {
        for &c in digits {
            match c {
                b'0'..=b'9' => {
                    mantissa = mantissa * 10 + u64::from(c - b'0');
                    count += 1;
                    if let Some(d) = decimals.as_mut() {
                        *d += 1;
                    }
                }
                b'.' if decimals.is_none() => decimals = Some(0),
                _ => {
                    plain = false;
                    break;
                }
            }
        }
    }
    if plain && (1..=15).contains(&count) {
        let v = mantissa as f64 / POW10[decimals.unwrap_or(0)];
        return Some(if negative { -v } else { v });
    }
    std::str::from_utf8(b).ok()?.parse().ok()
}

/// Streams samples out of a trace.
#[derive(Debug)]
pub struct TraceReader<R> {
    input: R,
    /// The current row, as bytes: rows are parsed without a UTF-8 pass.
    line: Vec<u8>,
    line_no: usize,
    channels: usize,
    last_t: f64,
}

impl<R: BufRead> TraceReader<R> {
    /// Reads and checks the header against the expected layout.
    pub fn new(mut input: R, channels: usize, six_axis: bool) -> Result<Self, TraceError> {
        let mut line = String::new();
        let mut line_no = 0;
        // The header is the first line that is not blank.
        loop {
            line.clear();
            line_no += 1;
            if input.read_line(&mut line)? == 0 {
                return Err(TraceError::Malformed {
                    line: line_no,
                    message: "the trace is empty: expected a header".into(),
                });
            }
            if !line.trim().is_empty() {
                break;
            }
        }
        let want = header(channels, six_axis);
        let got: String = line
            .trim()
            .trim_start_matches('\u{feff}')
            .split(',')
            .map(|c| c.trim().to_ascii_lowercase())
            .collect::<Vec<_>>()
            .join(",");
        if got != want {
            return Err(TraceError::Malformed {
                line: line_no,
                message: format!(
                    "bad header `{}`: expected `{want}` for the configured sensors",
                    line.trim()
                ),
            });
        }
        Ok(TraceReader {
            input,
            line: Vec::with_capacity(256),
            line_no,
            channels,
            last_t: f64::NEG_INFINITY,
        })
    }

    /// Reading columns per row.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The number of the line read last.
    pub fn line_no(&self) -> usize {
        self.line_no
    }

    /// Reads the next sample into `readings` (length `channels`) and returns
    /// its time, or `None` at the end.
    pub fn next_sample(&mut self, readings: &mut [f64]) -> Result<Option<f64>, TraceError> {
        loop {
            self.line.clear();
            self.line_no += 1;
            if self.input.read_until(b'\n', &mut self.line)? == 0 {
                return Ok(None);
            }
            let text = self.line.trim_ascii();
            if text.is_empty() {
                continue;
            }
            let line = self.line_no;
            let bad = |message: String| TraceError::Malformed { line, message };
            let mut fields = text.split(|b| *b == b',');
            let mut parse = |name: &dyn Fn() -> String| -> Result<f64, TraceError> {
                let raw = fields
                    .next()
                    .ok_or_else(|| bad(format!("too few columns: expected {}", self.channels + 1)))?
                    .trim_ascii();
                let shown = || String::from_utf8_lossy(raw).into_owned();
                let v = parse_f64(raw).ok_or_else(|| {
                    bad(format!(
                        "column `{}`: `{}` is not a number",
                        name(),
                        shown()
                    ))
                })?;
                if !v.is_finite() {
                    return Err(bad(format!(
                        "column `{}`: {} is not finite",
                        name(),
                        shown()
                    )));
                }
                Ok(v)
            };
            let t = parse(&|| "t".to_owned())?;
            for (i, slot) in readings.iter_mut().enumerate().take(self.channels) {
                *slot = parse(&|| format!("reading {}", i + 1))?;
            }
            if fields.next().is_some() {
                return Err(bad(format!(
                    "too many columns: expected {}",
                    self.channels + 1
                )));
            }
            if t < self.last_t {
                return Err(bad(format!(
                    "time goes backwards: {t} s after {} s",
                    self.last_t
                )));
            }
            self.last_t = t;
            return Ok(Some(t));
        }
    }
}

/// Writes a trace.
#[derive(Debug)]
pub struct TraceWriter<W: Write> {
    out: W,
}

impl<W: Write> TraceWriter<W> {
    pub fn new(mut out: W, channels: usize, six_axis: bool) -> std::io::Result<Self> {
        writeln!(out, "{}", header(channels, six_axis))?;
        Ok(TraceWriter { out })
    }

    /// One row: time to the microsecond, readings to the micronewton.
    pub fn row(&mut self, t: f64, readings: &[f64]) -> std::io::Result<()> {
        write!(self.out, "{t:.6}")?;
        for r in readings {
            write!(self.out, ",{r:.6}")?;
        }
        writeln!(self.out)
    }

    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_parse_exactly_as_the_standard_parser_does() {
        let mut rng = crate::rng::Rng::seed(7);
        for _ in 0..200_000 {
            let v = rng.uniform(-0.5, 0.5) * 10f64.powi(rng.uniform(0.0, 12.0) as i32 - 4);
            let decimals = rng.uniform(0.0, 12.0) as usize;
            for text in [
                format!("{v:.decimals$}"),
                format!("{v}"),
                format!("{v:e}"),
                format!("+{:.3}", v.abs()),
            ] {
                let want: f64 = text.parse().unwrap();
                let got = parse_f64(text.as_bytes()).unwrap();
                assert_eq!(got.to_bits(), want.to_bits(), "{text}");
            }
        }
        for bad in ["", "-", ".", "1.2.3", "1,5", "abc", "--1", "1e", "0x10"] {
            assert_eq!(parse_f64(bad.as_bytes()), None, "{bad:?}");
        }
        for odd in [".5", "5.", "-0.0", "inf", "NaN", "12345678901234567890"] {
            let want: f64 = odd.parse().unwrap();
            let got = parse_f64(odd.as_bytes()).unwrap();
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "{odd}"
            );
        }
    }

    fn read_all(text: &str) -> Result<Vec<(f64, Vec<f64>)>, TraceError> {
        let mut r = TraceReader::new(text.as_bytes(), 9, false)?;
        let mut buf = [0.0; 9];
        let mut out = Vec::new();
        while let Some(t) = r.next_sample(&mut buf)? {
            out.push((t, buf.to_vec()));
        }
        Ok(out)
    }

    const HEAD: &str = "t,f1x,f1y,f1z,f2x,f2y,f2z,f3x,f3y,f3z\n";

    #[test]
    fn a_written_trace_reads_back() {
        let mut w = TraceWriter::new(Vec::new(), 9, false).unwrap();
        w.row(0.0, &[1.0; 9]).unwrap();
        w.row(0.001, &[-0.5; 9]).unwrap();
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let rows = read_all(&text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].0, 0.001);
        assert_eq!(rows[1].1, vec![-0.5; 9]);
    }

    #[test]
    fn crlf_spaces_and_blank_lines_are_tolerated() {
        let text = format!(
            "{}\r\n0.0, 1,2,3,4,5,6,7,8,9\r\n\r\n0.001,1,2,3,4,5,6,7,8,9\r\n",
            HEAD.trim()
        );
        assert_eq!(read_all(&text).unwrap().len(), 2);
    }

    #[test]
    fn malformed_input_names_the_line_and_the_problem() {
        let cases = [
            ("t,a,b\n0,1,2\n", 1, "bad header"),
            (
                &format!("{HEAD}0,1,2,3,4,5,6,7,8\n") as &str,
                2,
                "too few columns",
            ),
            (
                &format!("{HEAD}0,1,2,3,4,5,6,7,8,9,10\n"),
                2,
                "too many columns",
            ),
            (
                &format!("{HEAD}0,1,2,3,4,5,6,7,8,9\n0.001,1,2,x,4,5,6,7,8,9\n"),
                3,
                "`x` is not a number",
            ),
            (&format!("{HEAD}0,1,2,3,NaN,5,6,7,8,9\n"), 2, "not finite"),
            (&format!("{HEAD}0,1,2,3,inf,5,6,7,8,9\n"), 2, "not finite"),
            (
                &format!("{HEAD}0.002,1,2,3,4,5,6,7,8,9\n0.001,1,2,3,4,5,6,7,8,9\n"),
                3,
                "backwards",
            ),
            ("", 1, "empty"),
        ];
        for (text, line, what) in cases {
            let err = read_all(text).unwrap_err();
            let msg = err.to_string();
            assert!(msg.starts_with(&format!("line {line}:")), "{msg}");
            assert!(msg.contains(what), "{msg}");
        }
    }

    #[test]
    fn six_axis_traces_have_their_own_header() {
        assert_eq!(header(6, true), "t,fx,fy,fz,mx,my,mz");
        let text = "t,fx,fy,fz,mx,my,mz\n0,1,2,3,0.1,0.2,0.3\n";
        let mut r = TraceReader::new(text.as_bytes(), 6, true).unwrap();
        let mut buf = [0.0; 6];
        assert_eq!(r.next_sample(&mut buf).unwrap(), Some(0.0));
        assert_eq!(buf[5], 0.3);
    }
}

//! Reading and writing matrices and action vectors as `.npy` or `.csv` files.
//!
//! * `.npy`: a 1-D array of length `n` (read as `n x 1`) or a 2-D array, in C or Fortran order,
//!   of any float (`f8`, `f4`) or integer dtype. Matrices are written as C-order `f8`.
//! * `.csv`: one row per line, comma-separated numbers, no header; blank lines are skipped.
//!   Numbers are written in Rust's shortest round-trip form, so a write/read cycle is exact.
//!
//! C-order `u1` (`uint8`) and little-endian `f4` (`float32`) `.npy` states can also be
//! memory-mapped ([`map_frames`]) and read a block of rows at a time, so `pp fit` whitens a
//! camera log larger than memory without an `f64` copy of it.
//!
//! Error locations count from 1 in CSV files (`line 4, column 2`) and from 0 in `.npy` files
//! (`element [3, 1]`, as numpy indexes them).
use crate::error::{CliError, FileError, Result};
use npyz::{NpyFile, Order, WriterBuilder};
use pp_linalg::{Mat, MatRef, RowMajor, Rows};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Largest accepted action id plus one: ids are used as indices, so a stray huge value
/// must not make the library allocate millions of empty partitions.
pub const MAX_ACTIONS: usize = 1 << 20;

/// A file format, chosen by the file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Comma-separated values, no header.
    Csv,
    /// Numpy's `.npy`.
    Npy,
}

impl Format {
    /// The format of `path` from its extension (case-insensitive), or an error naming the file.
    pub fn of(path: &Path) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        match ext.as_str() {
            "csv" => Ok(Format::Csv),
            "npy" => Ok(Format::Npy),
            _ => Err(CliError::file(path, FileError::Extension { found: ext })),
        }
    }
}

/// The numbers of a file, before they are interpreted as a matrix or as actions.
#[derive(Debug)]
enum Numbers {
    Float(Vec<f64>),
    Int(Vec<i128>),
}

/// A rectangular block of numbers in row-major order, with where it came from.
#[derive(Debug)]
struct Table {
    format: Format,
    /// The shape as stored (`[n]` for a 1-D `.npy` array).
    shape: Vec<u64>,
    rows: usize,
    cols: usize,
    numbers: Numbers,
    /// 1-based line number of each row (CSV only).
    lines: Vec<usize>,
}

impl Table {
    /// Human-readable location of entry `(i, j)`.
    fn at(&self, i: usize, j: usize) -> String {
        match self.format {
            Format::Csv => format!("line {}, column {}", self.lines[i], j + 1),
            Format::Npy if self.shape.len() == 1 => format!("element [{i}]"),
            Format::Npy => format!("element [{i}, {j}]"),
        }
    }

    /// Human-readable location of row `i` in a one-column table.
    fn at_row(&self, i: usize) -> String {
        match self.format {
            Format::Csv => format!("line {}", self.lines[i]),
            Format::Npy if self.shape.len() == 1 => format!("element [{i}]"),
            Format::Npy => format!("element [{i}, 0]"),
        }
    }
}

fn read_bytes(path: &Path) -> std::result::Result<Vec<u8>, FileError> {
    fs::read(path).map_err(|source| FileError::Io { action: "read", source })
}

fn parse_csv(text: &str) -> std::result::Result<Table, FileError> {
    let mut values = Vec::new();
    let mut lines = Vec::new();
    let mut cols = 0;
    for (k, line) in text.lines().enumerate() {
        let line_no = k + 1;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if lines.is_empty() {
            cols = fields.len();
        } else if fields.len() != cols {
            return Err(FileError::Ragged { line: line_no, found: fields.len(), first_line: lines[0], expected: cols });
        }
        for (j, field) in fields.iter().enumerate() {
            let value = field.parse::<f64>().map_err(|_| FileError::Parse {
                at: format!("line {line_no}, column {}", j + 1),
                text: (*field).to_string(),
            })?;
            values.push(value);
        }
        lines.push(line_no);
    }
    if lines.is_empty() {
        return Err(FileError::Empty);
    }
    let rows = lines.len();
    Ok(Table {
        format: Format::Csv,
        shape: vec![rows as u64, cols as u64],
        rows,
        cols,
        numbers: Numbers::Float(values),
        lines,
    })
}

/// Reads the elements of an `.npy` file as `T`, or gives the file back if its dtype is not `T`.
fn try_read<T: npyz::Deserialize, U>(
    file: NpyFile<&[u8]>,
    convert: impl Fn(T) -> U,
) -> std::result::Result<std::result::Result<Vec<U>, FileError>, NpyFile<&[u8]>> {
    let expected = file.len();
    let reader = file.try_data::<T>()?;
    Ok(reader.map(|r| r.map(&convert)).collect::<std::io::Result<Vec<U>>>().map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            FileError::Npy(format!("the data end early (the header announces {expected} values)"))
        } else {
            FileError::Npy(e.to_string())
        }
    }))
}

fn read_npy_numbers(file: NpyFile<&[u8]>) -> std::result::Result<Numbers, FileError> {
    macro_rules! attempt {
        ($file:ident, $t:ty, $variant:ident, $conv:expr) => {
            let $file = match try_read::<$t, _>($file, $conv) {
                Ok(values) => return values.map(Numbers::$variant),
                Err(file) => file,
            };
        };
    }
    attempt!(file, f64, Float, |x| x);
    attempt!(file, f32, Float, f64::from);
    attempt!(file, i64, Int, i128::from);
    attempt!(file, i32, Int, i128::from);
    attempt!(file, i16, Int, i128::from);
    attempt!(file, i8, Int, i128::from);
    attempt!(file, u64, Int, i128::from);
    attempt!(file, u32, Int, i128::from);
    attempt!(file, u16, Int, i128::from);
    attempt!(file, u8, Int, i128::from);
    Err(FileError::Dtype(file.dtype().descr()))
}

/// Checks that the header length an `.npy` file announces fits in the file. The reader
/// allocates that length before it reads, so a few corrupted bytes (a version 2 length is 32
/// bits) would otherwise ask for gigabytes.
fn check_npy_header_len(bytes: &[u8]) -> std::result::Result<(), FileError> {
    let (len, start) = match bytes {
        [0x93, b'N', b'U', b'M', b'P', b'Y', 1, _, a, b, ..] => (usize::from(u16::from_le_bytes([*a, *b])), 10),
        [0x93, b'N', b'U', b'M', b'P', b'Y', 2 | 3, _, a, b, c, d, ..] => {
            (usize::try_from(u32::from_le_bytes([*a, *b, *c, *d])).unwrap_or(usize::MAX), 12)
        }
        _ => return Ok(()), // not a header we know: the reader's own error describes it
    };
    if len > bytes.len() - start {
        return Err(FileError::Npy(format!(
            "the header announces {len} bytes but the file has only {} after the length field",
            bytes.len() - start
        )));
    }
    Ok(())
}

fn parse_npy(bytes: &[u8]) -> std::result::Result<Table, FileError> {
    check_npy_header_len(bytes)?;
    let file = NpyFile::new(bytes).map_err(|e| FileError::Npy(e.to_string()))?;
    let shape = file.shape().to_vec();
    let order = file.order();
    let (rows, cols) = match shape[..] {
        [n] => (n, 1),
        [n, d] => (n, d),
        _ => return Err(FileError::Shape { found: shape, expected: "a 1-D or 2-D array" }),
    };
    let (rows, cols) = match (usize::try_from(rows), usize::try_from(cols)) {
        (Ok(r), Ok(c)) if r.checked_mul(c).is_some() => (r, c),
        _ => return Err(FileError::Npy(format!("shape {shape:?} is too large"))),
    };
    if rows == 0 || cols == 0 {
        return Err(FileError::Empty);
    }
    let mut numbers = read_npy_numbers(file)?;
    if order == Order::Fortran && cols > 1 {
        fn to_c<T: Copy>(v: &[T], rows: usize, cols: usize) -> Vec<T> {
            (0..rows * cols).map(|k| v[(k % cols) * rows + k / cols]).collect()
        }
        numbers = match numbers {
            Numbers::Float(v) => Numbers::Float(to_c(&v, rows, cols)),
            Numbers::Int(v) => Numbers::Int(to_c(&v, rows, cols)),
        };
    }
    Ok(Table { format: Format::Npy, shape, rows, cols, numbers, lines: Vec::new() })
}

fn parse_table(format: Format, bytes: &[u8]) -> std::result::Result<Table, FileError> {
    match format {
        Format::Csv => match std::str::from_utf8(bytes) {
            Ok(text) => parse_csv(text),
            Err(e) => {
                Err(FileError::Parse { at: format!("byte {}", e.valid_up_to()), text: "<not UTF-8 text>".to_string() })
            }
        },
        Format::Npy => parse_npy(bytes),
    }
}

fn read_table(path: &Path) -> Result<Table> {
    let format = Format::of(path)?;
    let bytes = read_bytes(path).map_err(|e| CliError::file(path, e))?;
    parse_table(format, &bytes).map_err(|e| CliError::file(path, e))
}

fn table_to_matrix(table: &Table) -> std::result::Result<Mat<f64>, FileError> {
    let values: Vec<f64> = match &table.numbers {
        Numbers::Float(v) => v.clone(),
        Numbers::Int(v) => v.iter().map(|&x| x as f64).collect(),
    };
    if let Some(k) = values.iter().position(|x| !x.is_finite()) {
        return Err(FileError::NonFinite { at: table.at(k / table.cols, k % table.cols), value: values[k] });
    }
    Ok(pp_linalg::from_row_major(table.rows, table.cols, &values))
}

fn table_to_actions(table: &Table) -> std::result::Result<Vec<usize>, FileError> {
    if table.cols != 1 {
        return Err(FileError::Shape {
            found: table.shape.clone(),
            expected: "one action per sample (a 1-D array or a single column)",
        });
    }
    let bad = |i: usize, value: String, reason| FileError::Action { at: table.at_row(i), value, reason };
    let check = |i: usize, a: i128| -> std::result::Result<usize, FileError> {
        if a < 0 {
            Err(bad(i, a.to_string(), "negative"))
        } else if a >= MAX_ACTIONS as i128 {
            Err(bad(i, a.to_string(), "implausibly large (ids must be below 2^20)"))
        } else {
            Ok(a as usize)
        }
    };
    match &table.numbers {
        Numbers::Int(v) => v.iter().enumerate().map(|(i, &a)| check(i, a)).collect(),
        Numbers::Float(v) => v
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                if !x.is_finite() {
                    Err(FileError::NonFinite { at: table.at_row(i), value: x })
                } else if x.fract() != 0.0 {
                    Err(bad(i, x.to_string(), "not an integer"))
                } else {
                    // Saturating cast: out-of-range values are caught by `check`.
                    check(i, x as i128)
                }
            })
            .collect(),
    }
}

/// Reads an `n x D` matrix (a 1-D `.npy` array of length `n` is `n x 1`). Every value must be
/// finite; the error names the first one that is not.
pub fn read_matrix(path: &Path) -> Result<Mat<f64>> {
    let table = read_table(path)?;
    table_to_matrix(&table).map_err(|e| CliError::file(path, e))
}

/// Reads `n` action ids: a 1-D array, an `n x 1` array or a one-column CSV, of integers or of
/// floats with integral values, all non-negative.
pub fn read_actions(path: &Path) -> Result<Vec<usize>> {
    let table = read_table(path)?;
    table_to_actions(&table).map_err(|e| CliError::file(path, e))
}

/// [`read_matrix`] on a file's contents: `bytes` in `format`. The error does not name a file.
///
/// ```
/// use pp_cli::io::{Format, parse_matrix};
/// let m = parse_matrix(Format::Csv, b"1, 2\n3, 4\n").unwrap();
/// assert_eq!((m.nrows(), m.ncols(), m[(1, 0)]), (2, 2, 3.0));
/// assert!(parse_matrix(Format::Npy, b"not numpy").is_err());
/// ```
pub fn parse_matrix(format: Format, bytes: &[u8]) -> std::result::Result<Mat<f64>, FileError> {
    table_to_matrix(&parse_table(format, bytes)?)
}

/// [`read_actions`] on a file's contents: `bytes` in `format`. The error does not name a file.
pub fn parse_actions(format: Format, bytes: &[u8]) -> std::result::Result<Vec<usize>, FileError> {
    table_to_actions(&parse_table(format, bytes)?)
}

fn write_csv(out: &mut impl Write, m: MatRef<'_, f64>) -> std::io::Result<()> {
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            if j > 0 {
                out.write_all(b",")?;
            }
            write!(out, "{}", m[(i, j)])?;
        }
        out.write_all(b"\n")?;
    }
    out.flush()
}

fn write_npy(out: impl Write, m: MatRef<'_, f64>) -> std::io::Result<()> {
    let mut writer = npyz::WriteOptions::<f64>::new()
        .default_dtype()
        .shape(&[m.nrows() as u64, m.ncols() as u64])
        .writer(out)
        .begin_nd()?;
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            writer.push(&m[(i, j)])?;
        }
    }
    writer.finish()
}

/// Writes `m` to `path` in the format its extension names (`.npy`: C-order `f8`, shape `[n, d]`).
pub fn write_matrix(path: &Path, m: MatRef<'_, f64>) -> Result<()> {
    let format = Format::of(path)?;
    let io_err = |source| CliError::file(path, FileError::Io { action: "write", source });
    let file = BufWriter::new(fs::File::create(path).map_err(io_err)?);
    match format {
        Format::Csv => write_csv(&mut { file }, m),
        Format::Npy => write_npy(file, m),
    }
    .map_err(io_err)
}

/// Writes `text` to `path` (for the state map JSON).
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    fs::write(path, text).map_err(|source| CliError::file(path, FileError::Io { action: "write", source }))
}

/// Reads `path` as UTF-8 text (for the state map JSON).
pub fn read_text(path: &Path) -> Result<String> {
    fs::read_to_string(path).map_err(|source| CliError::file(path, FileError::Io { action: "read", source }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A fresh directory under the system temp dir, removed on drop.
    struct TempDir(PathBuf);
    impl TempDir {
        fn new(tag: &str) -> Self {
            let dir = std::env::temp_dir().join(format!("pp-cli-io-{tag}-{}", std::process::id()));
            let _ = fs::remove_dir_all(&dir);
            fs::create_dir_all(&dir).unwrap();
            TempDir(dir)
        }
        fn file(&self, name: &str) -> PathBuf {
            self.0.join(name)
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    fn sample() -> Mat<f64> {
        Mat::from_fn(4, 3, |i, j| (i as f64 - 1.5) * 0.1 + j as f64 / 3.0 + 1e-17 * (i * j) as f64)
    }

    fn write_npy_raw<T: npyz::AutoSerialize>(path: &Path, shape: &[u64], order: Order, values: &[T]) {
        let file = BufWriter::new(fs::File::create(path).unwrap());
        let mut w =
            npyz::WriteOptions::<T>::new().default_dtype().shape(shape).order(order).writer(file).begin_nd().unwrap();
        for v in values {
            w.push(v).unwrap();
        }
        w.finish().unwrap();
    }

    fn err_text(r: Result<impl std::fmt::Debug>) -> String {
        r.unwrap_err().to_string()
    }

    #[test]
    fn round_trips_are_exact() {
        let dir = TempDir::new("round");
        let m = sample();
        for name in ["m.csv", "m.npy", "m.CSV"] {
            let path = dir.file(name);
            write_matrix(&path, m.as_ref()).unwrap();
            let back = read_matrix(&path).unwrap();
            assert_eq!((back.nrows(), back.ncols()), (4, 3), "{name}");
            for i in 0..4 {
                for j in 0..3 {
                    assert_eq!(back[(i, j)].to_bits(), m[(i, j)].to_bits(), "{name} ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn reads_dtypes_orders_and_1d() {
        let dir = TempDir::new("dtypes");
        let p = dir.file("f32.npy");
        write_npy_raw(&p, &[2, 2], Order::C, &[1.5f32, 2.0, 3.0, 4.0]);
        let m = read_matrix(&p).unwrap();
        assert_eq!((m[(0, 0)], m[(0, 1)], m[(1, 0)]), (1.5, 2.0, 3.0));

        // Fortran order: memory holds column 0 then column 1.
        let p = dir.file("fortran.npy");
        write_npy_raw(&p, &[3, 2], Order::Fortran, &[1.0f64, 2.0, 3.0, 10.0, 20.0, 30.0]);
        let m = read_matrix(&p).unwrap();
        assert_eq!((m[(0, 1)], m[(2, 0)], m[(2, 1)]), (10.0, 3.0, 30.0));

        let p = dir.file("ints.npy");
        write_npy_raw(&p, &[3], Order::C, &[0i32, 2, 1]);
        let m = read_matrix(&p).unwrap();
        assert_eq!((m.nrows(), m.ncols(), m[(1, 0)]), (3, 1, 2.0));
        assert_eq!(read_actions(&p).unwrap(), vec![0, 2, 1]);

        let p = dir.file("u8.npy");
        write_npy_raw(&p, &[3, 1], Order::C, &[1u8, 0, 4]);
        assert_eq!(read_actions(&p).unwrap(), vec![1, 0, 4]);

        let p = dir.file("float_actions.npy");
        write_npy_raw(&p, &[2], Order::C, &[1.0f64, 0.0]);
        assert_eq!(read_actions(&p).unwrap(), vec![1, 0]);
    }

    #[test]
    fn reads_csv_actions_and_blank_lines() {
        let dir = TempDir::new("csvact");
        let p = dir.file("a.csv");
        fs::write(&p, "0\n2\r\n\n1.0\n").unwrap();
        assert_eq!(read_actions(&p).unwrap(), vec![0, 2, 1]);
        let p = dir.file("m.csv");
        fs::write(&p, " 1, 2\n3 ,4 \n\n").unwrap();
        let m = read_matrix(&p).unwrap();
        assert_eq!((m.nrows(), m.ncols(), m[(1, 0)]), (2, 2, 3.0));
    }

    #[test]
    fn malformed_files_have_clear_errors() {
        let dir = TempDir::new("bad");
        let p = dir.file("x.txt");
        fs::write(&p, "1,2\n").unwrap();
        assert!(err_text(read_matrix(&p)).contains("unsupported file extension \"txt\""));

        let missing = dir.file("missing.csv");
        let e = err_text(read_matrix(&missing));
        assert!(e.contains("missing.csv: cannot read the file"), "{e}");

        let p = dir.file("ragged.csv");
        fs::write(&p, "1,2\n3,4\n5\n").unwrap();
        let e = err_text(read_matrix(&p));
        assert!(e.contains("line 3 has 1 fields but line 1 has 2"), "{e}");

        let p = dir.file("header.csv");
        fs::write(&p, "x,y\n1,2\n").unwrap();
        let e = err_text(read_matrix(&p));
        assert!(e.contains("line 1, column 1: cannot parse \"x\""), "{e}");

        let p = dir.file("empty.csv");
        fs::write(&p, "\n\n").unwrap();
        assert!(err_text(read_matrix(&p)).ends_with("empty.csv: contains no data"));

        let p = dir.file("nan.csv");
        fs::write(&p, "1,2\n3,nan\n").unwrap();
        let e = err_text(read_matrix(&p));
        assert!(e.contains("nan.csv: line 2, column 2 is NaN"), "{e}");

        let p = dir.file("garbage.npy");
        fs::write(&p, b"this is not numpy").unwrap();
        assert!(err_text(read_matrix(&p)).contains("garbage.npy: not a valid .npy file"));

        let p = dir.file("truncated.npy");
        write_npy_raw(&p, &[4, 3], Order::C, &[0.5f64; 12]);
        let bytes = fs::read(&p).unwrap();
        fs::write(&p, &bytes[..bytes.len() - 8]).unwrap();
        let e = err_text(read_matrix(&p));
        assert!(e.contains("data end early"), "{e}");

        let p = dir.file("3d.npy");
        write_npy_raw(&p, &[2, 2, 2], Order::C, &[0.0f64; 8]);
        assert!(err_text(read_matrix(&p)).contains("has shape [2, 2, 2]; expected a 1-D or 2-D array"));

        let p = dir.file("inf.npy");
        write_npy_raw(&p, &[2, 2], Order::C, &[0.0f64, 1.0, f64::INFINITY, 2.0]);
        assert!(err_text(read_matrix(&p)).contains("element [1, 0] is inf"));

        let p = dir.file("bool.npy");
        write_npy_raw(&p, &[2], Order::C, &[true, false]);
        assert!(err_text(read_matrix(&p)).contains("unsupported .npy dtype"));
    }

    /// Found by the `npy` fuzz target: a version 2 header whose length field announces about
    /// 4 GB in a 96-byte file made the reader allocate it before failing.
    #[test]
    fn a_header_length_beyond_the_file_is_an_error_before_any_allocation() {
        let bytes = include_bytes!("../tests/data/npy_header_length_4gb.bin");
        assert_eq!(bytes.len(), 96);
        for r in [parse_matrix(Format::Npy, bytes).map(|_| ()), parse_actions(Format::Npy, bytes).map(|_| ())] {
            let e = r.unwrap_err().to_string();
            assert!(e.contains("the header announces 4177002614 bytes but the file has only 84"), "{e}");
        }
        // Version 1 (a 16-bit length) and a header one byte short of what it announces.
        let mut v1 = b"\x93NUMPY\x01\x00\x10\x00".to_vec();
        v1.extend(b"{'descr': '<f8'");
        let e = parse_matrix(Format::Npy, &v1).unwrap_err().to_string();
        assert!(e.contains("announces 16 bytes but the file has only 15"), "{e}");
    }

    #[test]
    fn bad_actions_are_rejected() {
        let dir = TempDir::new("badact");
        let p = dir.file("wide.csv");
        fs::write(&p, "0,1\n1,0\n").unwrap();
        assert!(err_text(read_actions(&p)).contains("one action per sample"));
        let p = dir.file("frac.csv");
        fs::write(&p, "0\n1.5\n").unwrap();
        assert!(err_text(read_actions(&p)).contains("line 2: action 1.5 is not an integer"));
        let p = dir.file("neg.npy");
        write_npy_raw(&p, &[3], Order::C, &[0i64, -1, 2]);
        assert!(err_text(read_actions(&p)).contains("element [1]: action -1 is negative"));
        let p = dir.file("huge.npy");
        write_npy_raw(&p, &[2], Order::C, &[0.0f64, 1e12]);
        assert!(err_text(read_actions(&p)).contains("implausibly large"));
        let p = dir.file("nan.npy");
        write_npy_raw(&p, &[2], Order::C, &[0.0f64, f64::NAN]);
        assert!(err_text(read_actions(&p)).contains("element [1] is NaN"));
    }

    #[test]
    fn write_errors_name_the_file() {
        let dir = TempDir::new("write");
        let m = sample();
        let e = err_text(write_matrix(&dir.file("no/such/dir/z.csv"), m.as_ref()));
        assert!(e.contains("z.csv: cannot write the file"), "{e}");
        assert!(err_text(write_matrix(&dir.file("z.json"), m.as_ref())).contains("unsupported file extension"));
    }
}

/// The element type of a memory-mapped frame file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FrameType {
    U8,
    F32,
}

/// A 2-D `.npy` array of `uint8` or `float32` frames, memory-mapped ([`map_frames`]): the
/// operating system pages the file in as the fit reads it, a block of rows at a time.
pub struct MappedFrames {
    map: memmap2::Mmap,
    offset: usize,
    rows: usize,
    cols: usize,
    kind: FrameType,
}

impl std::fmt::Debug for MappedFrames {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MappedFrames({} x {} {:?})", self.rows, self.cols, self.kind)
    }
}

impl MappedFrames {
    /// The number of frames (rows).
    pub fn n_rows(&self) -> usize {
        self.rows
    }
    /// The values per frame (columns).
    pub fn n_cols(&self) -> usize {
        self.cols
    }
    /// The numpy name of the element type.
    pub fn dtype(&self) -> &'static str {
        match self.kind {
            FrameType::U8 => "uint8",
            FrameType::F32 => "float32",
        }
    }
    /// The frames as a row source for the fit.
    pub fn source(&self) -> Box<dyn Rows + '_> {
        let data = &self.map[self.offset..];
        match self.kind {
            FrameType::U8 => Box::new(RowMajor::new(data, self.rows, self.cols).expect("the length was checked")),
            FrameType::F32 => Box::new(LeF32 { bytes: data, rows: self.rows, cols: self.cols }),
        }
    }
}

/// Little-endian `f32` values in a byte slice (a memory map need not align them for `f32`).
struct LeF32<'a> {
    bytes: &'a [u8],
    rows: usize,
    cols: usize,
}

impl Rows for LeF32<'_> {
    fn n_rows(&self) -> usize {
        self.rows
    }
    fn n_cols(&self) -> usize {
        self.cols
    }
    fn block(&self, start: usize, len: usize, out: &mut [f64]) {
        let from = start * self.cols * 4;
        for (o, b) in out.iter_mut().zip(self.bytes[from..from + len * self.cols * 4].chunks_exact(4)) {
            *o = f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        }
    }
}

/// Memory-maps `path` when it is a 2-D C-order `.npy` array of `uint8` or little-endian
/// `float32` values; `None` for any other file (read it with [`read_matrix`]).
///
/// The map is read-only; the file must not change while the command runs.
pub fn map_frames(path: &Path) -> Result<Option<MappedFrames>> {
    if Format::of(path)? != Format::Npy {
        return Ok(None);
    }
    let io = |source| CliError::file(path, FileError::Io { action: "read", source });
    let file = fs::File::open(path).map_err(io)?;
    // SAFETY: the map is only read, and the documentation asks that the file not change while
    // the command runs (a change would alter the values read, not memory safety of this
    // process's own allocations; memmap2 documents the same contract).
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
    check_npy_header_len(&map).map_err(|e| CliError::file(path, e))?;
    let Ok(npy) = NpyFile::new(&map[..]) else { return Ok(None) };
    let kind = match npy.dtype().descr().as_str() {
        "'|u1'" => FrameType::U8,
        "'<f4'" => FrameType::F32,
        _ => return Ok(None),
    };
    let ([rows, cols], Order::C) = (npy.shape(), npy.order()) else { return Ok(None) };
    let (Ok(rows), Ok(cols)) = (usize::try_from(*rows), usize::try_from(*cols)) else { return Ok(None) };
    let width = match kind {
        FrameType::U8 => 1,
        FrameType::F32 => 4,
    };
    let Some(bytes) = rows.checked_mul(cols).and_then(|v| v.checked_mul(width)) else { return Ok(None) };
    if rows == 0 || cols == 0 {
        return Err(CliError::file(path, FileError::Empty));
    }
    // The data are the file's last bytes, after the header.
    let Some(offset) = map.len().checked_sub(bytes) else {
        return Err(CliError::file(
            path,
            FileError::Npy(format!("the data end early (the header announces {} values)", rows * cols)),
        ));
    };
    Ok(Some(MappedFrames { map, offset, rows, cols, kind }))
}

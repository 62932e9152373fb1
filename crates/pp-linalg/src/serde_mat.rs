//! Serialises a faer `Mat<f64>` as a list of rows (`[[..], ..]`), the layout JSON users expect.
//!
//! Use with `#[serde(with = "pp_linalg::serde_mat")]`. Reading checks that every row has the
//! same length and that every value is finite, so a matrix read back is one that faer can
//! compute with.
use faer::Mat;
use serde::{Deserialize, Deserializer, Serialize, Serializer, de::Error};

/// Writes the matrix as nested rows.
pub fn serialize<S: Serializer>(m: &Mat<f64>, s: S) -> Result<S::Ok, S::Error> {
    let rows: Vec<Vec<f64>> = (0..m.nrows()).map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect()).collect();
    rows.serialize(s)
}

/// Reads nested rows; all rows must have the same length and every value must be finite.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat<f64>, D::Error> {
    let rows: Vec<Vec<f64>> = Vec::deserialize(d)?;
    let ncols = rows.first().map_or(0, Vec::len);
    if let Some(i) = rows.iter().position(|r| r.len() != ncols) {
        return Err(D::Error::custom(format!(
            "matrix row {i} has {} values but row 0 has {ncols}; every row needs the same number of values",
            rows[i].len()
        )));
    }
    for (i, row) in rows.iter().enumerate() {
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(D::Error::custom(format!("matrix entry [{i}, {j}] is {}; every value must be finite", row[j])));
        }
    }
    Ok(Mat::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::de::IntoDeserializer;
    use serde::de::value::Error as ValueError;

    fn read(rows: Vec<Vec<f64>>) -> Result<Mat<f64>, ValueError> {
        deserialize(IntoDeserializer::<ValueError>::into_deserializer(rows))
    }

    #[test]
    fn reads_rectangular_finite_rows() {
        let m = read(vec![vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0, 6.0]]).unwrap();
        assert_eq!((m.nrows(), m.ncols(), m[(2, 1)]), (3, 2, 6.0));
        assert_eq!(read(vec![]).unwrap().nrows(), 0);
    }

    #[test]
    fn rejects_ragged_rows() {
        let e = read(vec![vec![1.0, 2.0], vec![3.0]]).unwrap_err().to_string();
        assert!(e.contains("matrix row 1 has 1 values but row 0 has 2"), "{e}");
    }

    #[test]
    fn rejects_non_finite_values() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = read(vec![vec![1.0, 2.0], vec![3.0, bad]]).unwrap_err().to_string();
            assert!(e.contains("matrix entry [1, 1] is") && e.contains("must be finite"), "{e}");
        }
    }
}

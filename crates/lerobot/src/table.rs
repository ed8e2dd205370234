//! A column table written as one parquet file with the low-level column writer: the few column
//! kinds a LeRobot dataset needs (64-bit integers, 32-bit floats, strings, fixed-width float
//! vectors and string lists as parquet `LIST`s) and key-value metadata.

use anyhow::{Context as _, Result, bail};
use parquet::basic::{LogicalType, Repetition, Type as Physical};
use parquet::data_type::{ByteArray, ByteArrayType, FloatType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{Type, TypePtr};
use std::path::Path;
use std::sync::Arc;

/// The values of one column, one entry (or one `width`-long run) per row.
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// `int64`.
    Int64(Vec<i64>),
    /// `float` (32-bit).
    Float32(Vec<f32>),
    /// `string` (UTF-8 byte array).
    Utf8(Vec<String>),
    /// A `LIST` of exactly `width` floats per row, row after row in `values`.
    Float32Vector {
        /// Floats per row.
        width: usize,
        /// `rows × width` values.
        values: Vec<f32>,
    },
    /// A `LIST` of strings per row.
    Utf8List(Vec<Vec<String>>),
}

impl Column {
    fn rows(&self) -> usize {
        match self {
            Column::Int64(v) => v.len(),
            Column::Float32(v) => v.len(),
            Column::Utf8(v) => v.len(),
            Column::Float32Vector { width, values } => values.len() / width.max(&1),
            Column::Utf8List(v) => v.len(),
        }
    }

    fn schema(&self, name: &str) -> Result<TypePtr> {
        let leaf = |physical: Physical, utf8: bool, repetition: Repetition, name: &str| -> Result<Type> {
            let logical = if utf8 { Some(LogicalType::String) } else { None };
            Ok(Type::primitive_type_builder(name, physical).with_repetition(repetition).with_logical_type(logical).build()?)
        };
        let list = |element: Type| -> Result<Type> {
            let repeated =
                Type::group_type_builder("list").with_repetition(Repetition::REPEATED).with_fields(vec![Arc::new(element)]).build()?;
            Ok(Type::group_type_builder(name)
                .with_repetition(Repetition::REQUIRED)
                .with_logical_type(Some(LogicalType::List))
                .with_fields(vec![Arc::new(repeated)])
                .build()?)
        };
        Ok(Arc::new(match self {
            Column::Int64(_) => leaf(Physical::INT64, false, Repetition::REQUIRED, name)?,
            Column::Float32(_) => leaf(Physical::FLOAT, false, Repetition::REQUIRED, name)?,
            Column::Utf8(_) => leaf(Physical::BYTE_ARRAY, true, Repetition::REQUIRED, name)?,
            Column::Float32Vector { .. } => list(leaf(Physical::FLOAT, false, Repetition::REQUIRED, "element")?)?,
            Column::Utf8List(_) => list(leaf(Physical::BYTE_ARRAY, true, Repetition::REQUIRED, "element")?)?,
        }))
    }
}

/// Named columns of equal length, and the file's key-value metadata.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Columns in file order.
    pub columns: Vec<(String, Column)>,
    /// Key-value metadata of the file (`pandas` for an index column, ...).
    pub metadata: Vec<(String, String)>,
}

impl Table {
    /// Adds a column.
    pub fn with(mut self, name: &str, column: Column) -> Table {
        self.columns.push((name.to_string(), column));
        self
    }

    /// Rows of the table.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.rows())
    }

    /// Writes the table as one row group into `path` (parent directories created).
    pub fn write(&self, path: &Path) -> Result<()> {
        let rows = self.rows();
        for (name, column) in &self.columns {
            if column.rows() != rows {
                bail!("column {name} has {} rows, the table {rows}", column.rows());
            }
        }
        let fields = self.columns.iter().map(|(name, c)| c.schema(name)).collect::<Result<Vec<_>>>()?;
        let schema = Arc::new(Type::group_type_builder("schema").with_fields(fields).build()?);
        let metadata = self.metadata.iter().map(|(k, v)| KeyValue::new(k.clone(), v.clone())).collect::<Vec<_>>();
        let properties = WriterProperties::builder()
            .set_created_by(format!("lfgp {}", env!("CARGO_PKG_VERSION")))
            .set_key_value_metadata((!metadata.is_empty()).then_some(metadata))
            .build();
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = SerializedFileWriter::new(file, schema, Arc::new(properties))?;
        let mut group = writer.next_row_group()?;
        for (_, column) in &self.columns {
            let mut out = group.next_column()?.context("the writer has fewer columns than the schema")?;
            match column {
                Column::Int64(v) => {
                    out.typed::<Int64Type>().write_batch(v, None, None)?;
                }
                Column::Float32(v) => {
                    out.typed::<FloatType>().write_batch(v, None, None)?;
                }
                Column::Utf8(v) => {
                    let bytes: Vec<ByteArray> = v.iter().map(|s| ByteArray::from(s.as_bytes().to_vec())).collect();
                    out.typed::<ByteArrayType>().write_batch(&bytes, None, None)?;
                }
                Column::Float32Vector { width, values } => {
                    let (def, rep) = list_levels(std::iter::repeat_n(*width, rows));
                    out.typed::<FloatType>().write_batch(values, Some(&def), Some(&rep))?;
                }
                Column::Utf8List(v) => {
                    let (def, rep) = list_levels(v.iter().map(Vec::len));
                    let bytes: Vec<ByteArray> = v.iter().flatten().map(|s| ByteArray::from(s.as_bytes().to_vec())).collect();
                    out.typed::<ByteArrayType>().write_batch(&bytes, Some(&def), Some(&rep))?;
                }
            }
            out.close()?;
        }
        group.close()?;
        writer.close()?;
        Ok(())
    }
}

/// Definition and repetition levels of a required list of required elements, one list per
/// row of the given lengths: an element is at definition level 1, an empty list is one entry at
/// level 0; the first element of a row starts at repetition level 0, the others continue at 1.
fn list_levels(lengths: impl Iterator<Item = usize>) -> (Vec<i16>, Vec<i16>) {
    let (mut def, mut rep) = (Vec::new(), Vec::new());
    for n in lengths {
        if n == 0 {
            def.push(0);
            rep.push(0);
        }
        for i in 0..n {
            def.push(1);
            rep.push(if i == 0 { 0 } else { 1 });
        }
    }
    (def, rep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;

    #[test]
    fn every_column_kind_reads_back_row_by_row() {
        let dir = lfgp_test_support::scratch("parquet-table");
        let path = dir.path().join("t/file.parquet");
        let table = Table::default()
            .with("index", Column::Int64(vec![0, 1]))
            .with("timestamp", Column::Float32(vec![0.0, 0.05]))
            .with("name", Column::Utf8(vec!["reach".into(), "lift".into()]))
            .with("observation.state", Column::Float32Vector { width: 3, values: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0] })
            .with("tasks", Column::Utf8List(vec![vec!["a".into(), "b".into()], vec![]]));
        let mut table = table;
        table.metadata.push(("note".into(), "{}".into()));
        table.write(&path).unwrap();
        let reader = SerializedFileReader::new(std::fs::File::open(&path).unwrap()).unwrap();
        let kv = reader.metadata().file_metadata().key_value_metadata().unwrap();
        assert_eq!((kv[0].key.as_str(), kv[0].value.as_deref()), ("note", Some("{}")));
        let rows: Vec<_> = reader.get_row_iter(None).unwrap().map(|r| r.unwrap()).collect();
        assert_eq!(rows.len(), 2);
        let second: Vec<(String, Field)> = rows[1].get_column_iter().map(|(n, f)| (n.clone(), f.clone())).collect();
        assert_eq!(second[0], ("index".into(), Field::Long(1)));
        assert_eq!(second[1], ("timestamp".into(), Field::Float(0.05)));
        assert_eq!(second[2], ("name".into(), Field::Str("lift".into())));
        assert_eq!(format!("{}", second[3].1), "[4.0, 5.0, 6.0]");
        assert_eq!(format!("{}", second[4].1), "[]");
        assert_eq!(format!("{}", rows[0].get_column_iter().nth(4).unwrap().1), "[\"a\", \"b\"]");
        let bad = Table::default().with("a", Column::Int64(vec![1])).with("b", Column::Int64(vec![]));
        assert!(bad.write(&dir.path().join("bad.parquet")).unwrap_err().to_string().contains("column b has 0 rows"));
    }
}

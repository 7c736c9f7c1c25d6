//! Parquet files through Arrow: the column types LeRobot's files hold, the writer settings, and
//! typed access to a read column that names the file and column when it is not what it should be.

use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{BinaryBuilder, StringBuilder};
use arrow_array::{
    Array, ArrayRef, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array,
    LargeBinaryArray, LargeStringArray, ListArray, RecordBatch, StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use crate::DatasetError;

/// A vector feature's column type: pyarrow's `fixed_size_list<element: T>[n]`.
pub fn vector_type(element: DataType, n: usize) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("element", element, true)), n as i32)
}

/// An image feature's column type: Hugging Face's `Image`, `struct<bytes: binary, path: string>`.
pub fn image_type() -> DataType {
    DataType::Struct(image_fields())
}

fn image_fields() -> Fields {
    Fields::from(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)])
}

pub fn f32_vectors(rows: &[Vec<f32>], n: usize) -> ArrayRef {
    let values: Float32Array = rows.iter().flatten().copied().collect::<Vec<_>>().into();
    Arc::new(FixedSizeListArray::new(
        Arc::new(Field::new("element", DataType::Float32, true)),
        n as i32,
        Arc::new(values),
        None,
    ))
}

pub fn f64_vectors(rows: &[Vec<f64>], n: usize) -> ArrayRef {
    let values: Float64Array = rows.iter().flatten().copied().collect::<Vec<_>>().into();
    Arc::new(FixedSizeListArray::new(
        Arc::new(Field::new("element", DataType::Float64, true)),
        n as i32,
        Arc::new(values),
        None,
    ))
}

pub fn images(bytes: &[&[u8]]) -> ArrayRef {
    let mut b = BinaryBuilder::new();
    let mut p = StringBuilder::new();
    for x in bytes {
        b.append_value(x);
        p.append_null();
    }
    Arc::new(StructArray::new(image_fields(), vec![Arc::new(b.finish()), Arc::new(p.finish())], None))
}

pub fn i64s(v: impl IntoIterator<Item = i64>) -> ArrayRef {
    Arc::new(Int64Array::from_iter_values(v))
}

pub fn f64s(v: impl IntoIterator<Item = f64>) -> ArrayRef {
    Arc::new(Float64Array::from_iter_values(v))
}

pub fn f32s(v: impl IntoIterator<Item = f32>) -> ArrayRef {
    Arc::new(Float32Array::from_iter_values(v))
}

pub fn bools(v: impl IntoIterator<Item = bool>) -> ArrayRef {
    Arc::new(v.into_iter().map(Some).collect::<BooleanArray>())
}

pub fn strings<'a>(v: impl IntoIterator<Item = &'a str>) -> ArrayRef {
    Arc::new(v.into_iter().map(Some).collect::<StringArray>())
}

/// Snappy (pyarrow's default) and dictionaries large enough to hold an episode's frames, so a
/// frame held over several rows is stored once per row group.
fn properties() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_dictionary_page_size_limit(16 << 20)
        .set_max_row_group_row_count(Some(1 << 20))
        .build()
}

/// A Parquet file being written, one row group per `write_group`.
pub struct Writer {
    inner: ArrowWriter<std::fs::File>,
    schema: Arc<Schema>,
    path: std::path::PathBuf,
}

impl Writer {
    pub fn create(path: &Path, schema: Arc<Schema>) -> Result<Self, DatasetError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
        }
        let file = std::fs::File::create(path).map_err(|e| DatasetError::io(path, e))?;
        let inner = ArrowWriter::try_new(file, schema.clone(), Some(properties()))
            .map_err(|source| DatasetError::Parquet { path: path.display().to_string(), source })?;
        Ok(Writer { inner, schema, path: path.to_path_buf() })
    }

    fn err(&self, source: parquet::errors::ParquetError) -> DatasetError {
        DatasetError::Parquet { path: self.path.display().to_string(), source }
    }

    /// Writes `columns` (in the schema's order) as one row group.
    pub fn write_group(&mut self, columns: Vec<ArrayRef>) -> Result<(), DatasetError> {
        let batch = RecordBatch::try_new(self.schema.clone(), columns)
            .map_err(|source| DatasetError::Arrow { path: self.path.display().to_string(), source })?;
        self.inner.write(&batch).map_err(|e| self.err(e))?;
        self.inner.flush().map_err(|e| self.err(e))
    }

    /// Bytes written so far (row groups flushed).
    pub fn bytes_written(&self) -> usize {
        self.inner.bytes_written()
    }

    pub fn finish(self) -> Result<(), DatasetError> {
        let path = self.path.clone();
        self.inner
            .close()
            .map(|_| ())
            .map_err(|source| DatasetError::Parquet { path: path.display().to_string(), source })
    }
}

/// Every row of a Parquet file, as record batches, with the file's schema.
pub fn read(path: &Path) -> Result<(Arc<Schema>, Vec<RecordBatch>), DatasetError> {
    let perr = |source| DatasetError::Parquet { path: path.display().to_string(), source };
    let file = std::fs::File::open(path).map_err(|e| DatasetError::io(path, e))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(perr)?;
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(perr)?;
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| DatasetError::Arrow { path: path.display().to_string(), source })?;
    Ok((schema, batches))
}

/// The `*/*.parquet` files under `dir` (LeRobot's chunk-XXX/file-YYY.parquet), in order.
pub fn files_under(dir: &Path) -> Result<Vec<std::path::PathBuf>, DatasetError> {
    let mut out = Vec::new();
    let mut chunks: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| DatasetError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    chunks.sort();
    for c in chunks {
        let mut files: Vec<_> = std::fs::read_dir(&c)
            .map_err(|e| DatasetError::io(&c, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
            .collect();
        files.sort();
        out.extend(files);
    }
    Ok(out)
}

/// One read column, named for errors.
pub struct Column<'a> {
    pub array: &'a ArrayRef,
    pub file: &'a Path,
    pub name: String,
}

impl<'a> Column<'a> {
    pub fn of(batch: &'a RecordBatch, file: &'a Path, name: &str) -> Result<Column<'a>, DatasetError> {
        batch
            .column_by_name(name)
            .map(|array| Column { array, file, name: name.to_string() })
            .ok_or_else(|| DatasetError::format(file, format!("no column `{name}`")))
    }

    fn wrong(&self, want: &str) -> DatasetError {
        DatasetError::format(
            self.file,
            format!("column `{}` is {}, expected {want}", self.name, self.array.data_type()),
        )
    }

    /// Integers (any width LeRobot writes) as i64.
    pub fn i64s(&self) -> Result<Vec<i64>, DatasetError> {
        if !self.array.data_type().is_integer() {
            return Err(self.wrong("integers"));
        }
        let cast = self.cast(&DataType::Int64, "integers")?;
        Ok(cast.as_any().downcast_ref::<Int64Array>().ok_or_else(|| self.wrong("integers"))?.values().to_vec())
    }

    /// Floats (f32 or f64) as f64.
    pub fn f64s(&self) -> Result<Vec<f64>, DatasetError> {
        if !matches!(self.array.data_type(), DataType::Float32 | DataType::Float64) {
            return Err(self.wrong("floats"));
        }
        let cast = self.cast(&DataType::Float64, "floats")?;
        Ok(cast.as_any().downcast_ref::<Float64Array>().ok_or_else(|| self.wrong("floats"))?.values().to_vec())
    }

    /// The column as `to` (Arrow's own cast: widening integers, f32 to f64).
    fn cast(&self, to: &DataType, want: &str) -> Result<ArrayRef, DatasetError> {
        arrow_cast::cast(self.array, to).map_err(|_| self.wrong(want))
    }

    pub fn bools(&self) -> Result<Vec<bool>, DatasetError> {
        let a = self.array.as_any().downcast_ref::<BooleanArray>().ok_or_else(|| self.wrong("booleans"))?;
        Ok((0..a.len()).map(|i| a.value(i)).collect())
    }

    /// Strings, a null as `None`.
    pub fn strings(&self) -> Result<Vec<Option<String>>, DatasetError> {
        if let Some(a) = self.array.as_any().downcast_ref::<StringArray>() {
            Ok((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i).to_string())).collect())
        } else if let Some(a) = self.array.as_any().downcast_ref::<LargeStringArray>() {
            Ok((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i).to_string())).collect())
        } else {
            Err(self.wrong("strings"))
        }
    }

    /// Floats that may be null.
    pub fn optional_f64s(&self) -> Result<Vec<Option<f64>>, DatasetError> {
        let values = self.f64s()?;
        Ok(values.into_iter().enumerate().map(|(i, v)| self.array.is_valid(i).then_some(v)).collect())
    }

    /// Each row's list of strings (the episodes' `tasks`).
    pub fn string_lists(&self) -> Result<Vec<Vec<String>>, DatasetError> {
        let a = self.array.as_any().downcast_ref::<ListArray>().ok_or_else(|| self.wrong("lists of strings"))?;
        (0..a.len())
            .map(|i| {
                let inner = a.value(i);
                let col = Column { array: &inner, file: self.file, name: self.name.clone() };
                Ok(col.strings()?.into_iter().flatten().collect())
            })
            .collect()
    }

    /// Fixed-size float vectors of length `n`, each as f64.
    pub fn vectors(&self, n: usize) -> Result<Vec<Vec<f64>>, DatasetError> {
        let a =
            self.array.as_any().downcast_ref::<FixedSizeListArray>().ok_or_else(|| self.wrong("fixed-size lists"))?;
        if a.value_length() as usize != n {
            return Err(DatasetError::format(
                self.file,
                format!("column `{}` holds vectors of {}, expected {n}", self.name, a.value_length()),
            ));
        }
        let inner = a.values();
        let col = Column { array: inner, file: self.file, name: self.name.clone() };
        let flat = col.f64s()?;
        let offset = a.offset() * n;
        Ok((0..a.len()).map(|i| flat[offset + i * n..offset + (i + 1) * n].to_vec()).collect())
    }

    /// An `Image` column's encoded bytes per row.
    pub fn image_bytes(&self) -> Result<Vec<Vec<u8>>, DatasetError> {
        let s = self.array.as_any().downcast_ref::<StructArray>().ok_or_else(|| self.wrong("an image struct"))?;
        let bytes = s.column_by_name("bytes").ok_or_else(|| self.wrong("an image struct with `bytes`"))?;
        let row = |i: usize, valid: bool, v: &[u8]| -> Result<Vec<u8>, DatasetError> {
            if valid {
                Ok(v.to_vec())
            } else {
                Err(DatasetError::format(
                    self.file,
                    format!(
                        "column `{}` row {i} holds an image by path, not bytes: only embedded images are read",
                        self.name
                    ),
                ))
            }
        };
        if let Some(b) = bytes.as_any().downcast_ref::<BinaryArray>() {
            (0..b.len()).map(|i| row(i, b.is_valid(i), if b.is_valid(i) { b.value(i) } else { &[] })).collect()
        } else if let Some(b) = bytes.as_any().downcast_ref::<LargeBinaryArray>() {
            (0..b.len()).map(|i| row(i, b.is_valid(i), if b.is_valid(i) { b.value(i) } else { &[] })).collect()
        } else {
            Err(self.wrong("an image struct with binary `bytes`"))
        }
    }
}

//! How a TOML value becomes a key's type: numbers checked finite and in range, arrays of the
//! right length, with messages that say what was expected and what was found.

use toml::Value;

/// A type that a scenario key can hold.
pub trait KeyValue: Sized {
    fn from_value(value: &Value) -> Result<Self, String>;
}

pub(super) fn type_name(value: &Value) -> &'static str {
    match value {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

impl KeyValue for f64 {
    fn from_value(value: &Value) -> Result<f64, String> {
        let number = match value {
            Value::Float(f) => *f,
            Value::Integer(i) => *i as f64,
            other => return Err(format!("expected a number, found {}", type_name(other))),
        };
        if number.is_finite() {
            Ok(number)
        } else {
            Err(format!("expected a finite number, found {number}"))
        }
    }
}

impl KeyValue for u32 {
    fn from_value(value: &Value) -> Result<u32, String> {
        match value {
            Value::Integer(i) => u32::try_from(*i)
                .map_err(|_| format!("expected a whole number from 0 to {}, found {i}", u32::MAX)),
            other => Err(format!("expected a whole number, found {}", type_name(other))),
        }
    }
}

impl KeyValue for u64 {
    fn from_value(value: &Value) -> Result<u64, String> {
        match value {
            Value::Integer(i) => {
                u64::try_from(*i).map_err(|_| format!("expected a non-negative whole number, found {i}"))
            }
            other => Err(format!("expected a whole number, found {}", type_name(other))),
        }
    }
}

impl KeyValue for bool {
    fn from_value(value: &Value) -> Result<bool, String> {
        match value {
            Value::Boolean(b) => Ok(*b),
            other => Err(format!("expected true or false, found {}", type_name(other))),
        }
    }
}

impl KeyValue for [f64; 3] {
    fn from_value(value: &Value) -> Result<[f64; 3], String> {
        match value {
            Value::Array(items) if items.len() == 3 => {
                let mut out = [0.0; 3];
                for (slot, item) in out.iter_mut().zip(items) {
                    *slot = f64::from_value(item)?;
                }
                Ok(out)
            }
            Value::Array(items) => Err(format!("expected 3 numbers [x, y, z], found {}", items.len())),
            other => Err(format!("expected [x, y, z], found {}", type_name(other))),
        }
    }
}

impl KeyValue for [u32; 2] {
    fn from_value(value: &Value) -> Result<[u32; 2], String> {
        match value {
            Value::Array(items) if items.len() == 2 => Ok([u32::from_value(&items[0])?, u32::from_value(&items[1])?]),
            other => Err(format!("expected [first, end), found {}", type_name(other))),
        }
    }
}

impl<T: KeyValue> KeyValue for Option<T> {
    fn from_value(value: &Value) -> Result<Option<T>, String> {
        T::from_value(value).map(Some)
    }
}

impl<T: KeyValue> KeyValue for Vec<T> {
    fn from_value(value: &Value) -> Result<Vec<T>, String> {
        match value {
            Value::Array(items) => items
                .iter()
                .enumerate()
                .map(|(i, item)| T::from_value(item).map_err(|e| format!("entry {i}: {e}")))
                .collect(),
            other => Err(format!("expected an array, found {}", type_name(other))),
        }
    }
}


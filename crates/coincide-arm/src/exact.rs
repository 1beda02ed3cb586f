//! Fixed-size arrays in settings files, read with their length checked.
//!
//! serde reads `[T; N]` by taking N values and leaving the rest unread, and the TOML
//! reader does not complain about what is left: `face_height_mm = [10, 20, 30]` would be
//! read as `[10, 20]`. These deserializers read the whole array and refuse any other
//! length, naming the length wanted: use them with
//! `#[serde(deserialize_with = "coincide_arm::exact::array")]` (or `option_array` for an
//! `Option<[T; N]>` with `#[serde(default)]`).

use serde::de::{Deserialize, Deserializer, Error};

/// An array of exactly `N` values.
pub fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let values: Vec<T> = Vec::deserialize(d)?;
    let len = values.len();
    values
        .try_into()
        .map_err(|_| D::Error::invalid_length(len, &format!("an array of {N} values").as_str()))
}

/// An optional array of exactly `N` values (absent is `None`).
pub fn option_array<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let values: Option<Vec<T>> = Option::deserialize(d)?;
    values
        .map(|v| {
            let len = v.len();
            v.try_into().map_err(|_| {
                D::Error::invalid_length(len, &format!("an array of {N} values").as_str())
            })
        })
        .transpose()
}

#[cfg(test)]
mod tests {
    #[derive(Debug, serde::Deserialize)]
    struct Plain {
        #[allow(dead_code)]
        range: [f64; 2],
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Checked {
        #[serde(deserialize_with = "super::array")]
        range: [f64; 2],
        #[serde(default, deserialize_with = "super::option_array")]
        point: Option<[f64; 3]>,
    }

    #[test]
    fn an_array_of_the_wrong_length_is_refused() {
        // Why this module exists: the plain array drops the third value silently.
        assert!(toml::from_str::<Plain>("range = [10, 20, 30]").is_ok());
        let e = toml::from_str::<Checked>("range = [10, 20, 30]").unwrap_err();
        assert!(
            e.to_string()
                .contains("invalid length 3, expected an array of 2 values"),
            "{e}"
        );
        assert!(toml::from_str::<Checked>("range = [10]").is_err());
        let ok = toml::from_str::<Checked>("range = [10, 20]").unwrap();
        assert_eq!((ok.range, ok.point), ([10.0, 20.0], None));
        let p = toml::from_str::<Checked>("range = [1, 2]\npoint = [1, 2, 3]").unwrap();
        assert_eq!(p.point, Some([1.0, 2.0, 3.0]));
        assert!(toml::from_str::<Checked>("range = [1, 2]\npoint = [1, 2]").is_err());
        assert!(serde_json::from_str::<Checked>(r#"{"range": [1, 2, 3]}"#).is_err());
    }
}

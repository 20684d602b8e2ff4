//! Serde for a settings section whose keys are flat but whose fields are nested (the `[qc]`
//! key `bias_run_warn_sigma` is `QcThresholds::bias_run_sigma.warn`; the `[sensors]` keys of
//! the datasheet sit beside the daemon's own sampling keys): one list of keys gives the
//! serialised order, the keys accepted and the error naming an unknown one, exactly as a derive
//! with `deny_unknown_fields` and `default` would. (`#[serde(flatten)]` would nest the types
//! but cannot be combined with `deny_unknown_fields`.)

/// Implements `Serialize` and `Deserialize` for `$ty` as the flat struct `$name` whose keys are
/// listed in order, each with its type and the (possibly nested) field path it reads and
/// writes; `skip_if` leaves a key out of the output as serde's `skip_serializing_if` does.
/// Missing keys keep `$ty::default()`'s values; an unknown or repeated key is an error naming
/// it (and, for an unknown one, every key allowed).
macro_rules! flat_serde {
    (
        $ty:ident as $name:literal {
            $( $key:ident : $fty:ty => $($path:ident).+ $(, skip_if $skip:path)? ; )*
        }
    ) => {
        impl ::serde::Serialize for $ty {
            fn serialize<S: ::serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                use ::serde::ser::SerializeStruct;
                let mut len = 0;
                $({
                    // Unused where the key has no `skip_if`.
                    let _value = &self.$($path).+;
                    if !(false $(|| $skip(_value))?) {
                        len += 1;
                    }
                })*
                let mut out = serializer.serialize_struct($name, len)?;
                $({
                    let value = &self.$($path).+;
                    if false $(|| $skip(value))? {
                        out.skip_field(stringify!($key))?;
                    } else {
                        out.serialize_field(stringify!($key), value)?;
                    }
                })*
                out.end()
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $ty {
            fn deserialize<D: ::serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                const FIELDS: &[&str] = &[$(stringify!($key)),*];

                #[allow(non_camel_case_types)]
                #[derive(Clone, Copy)]
                enum Field {
                    $($key),*
                }

                impl<'de> ::serde::Deserialize<'de> for Field {
                    fn deserialize<D: ::serde::Deserializer<'de>>(
                        deserializer: D,
                    ) -> Result<Self, D::Error> {
                        struct FieldVisitor;
                        impl ::serde::de::Visitor<'_> for FieldVisitor {
                            type Value = Field;
                            fn expecting(
                                &self,
                                f: &mut ::std::fmt::Formatter<'_>,
                            ) -> ::std::fmt::Result {
                                f.write_str("field identifier")
                            }
                            fn visit_str<E: ::serde::de::Error>(self, key: &str) -> Result<Field, E> {
                                match key {
                                    $(stringify!($key) => Ok(Field::$key),)*
                                    _ => Err(E::unknown_field(key, FIELDS)),
                                }
                            }
                        }
                        deserializer.deserialize_identifier(FieldVisitor)
                    }
                }

                struct StructVisitor;
                impl<'de> ::serde::de::Visitor<'de> for StructVisitor {
                    type Value = $ty;
                    fn expecting(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                        f.write_str(concat!("struct ", $name))
                    }
                    fn visit_seq<A: ::serde::de::SeqAccess<'de>>(
                        self,
                        mut seq: A,
                    ) -> Result<$ty, A::Error> {
                        let mut out = <$ty as Default>::default();
                        $(match seq.next_element::<$fty>()? {
                            Some(value) => out.$($path).+ = value,
                            None => return Ok(out),
                        })*
                        Ok(out)
                    }
                    fn visit_map<A: ::serde::de::MapAccess<'de>>(
                        self,
                        mut map: A,
                    ) -> Result<$ty, A::Error> {
                        let mut out = <$ty as Default>::default();
                        let mut seen = [false; FIELDS.len()];
                        while let Some(field) = map.next_key::<Field>()? {
                            if ::std::mem::replace(&mut seen[field as usize], true) {
                                return Err(<A::Error as ::serde::de::Error>::duplicate_field(
                                    FIELDS[field as usize],
                                ));
                            }
                            match field {
                                $(Field::$key => out.$($path).+ = map.next_value::<$fty>()?,)*
                            }
                        }
                        Ok(out)
                    }
                }

                deserializer.deserialize_struct($name, FIELDS, StructVisitor)
            }
        }
    };
}

pub(crate) use flat_serde;

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
    struct Pair {
        warn: f64,
        fail: f64,
    }

    /// The shape this macro replaces: a flat derive with `deny_unknown_fields` and `default`.
    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Derived {
        rate_hz: u32,
        limit_warn: f64,
        limit_fail: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        sigma: Option<f64>,
    }

    impl Default for Derived {
        fn default() -> Self {
            Derived { rate_hz: 100, limit_warn: 3.0, limit_fail: 5.0, sigma: None }
        }
    }

    #[derive(Debug, PartialEq)]
    struct Nested {
        rate_hz: u32,
        limit: Pair,
        sigma: Option<f64>,
        not_a_key: bool,
    }

    impl Default for Nested {
        fn default() -> Self {
            Nested {
                rate_hz: 100,
                limit: Pair { warn: 3.0, fail: 5.0 },
                sigma: None,
                not_a_key: true,
            }
        }
    }

    flat_serde! {
        Nested as "Derived" {
            rate_hz: u32 => rate_hz;
            limit_warn: f64 => limit.warn;
            limit_fail: f64 => limit.fail;
            sigma: Option<f64> => sigma, skip_if Option::is_none;
        }
    }

    fn both(text: &str) -> (Result<Derived, String>, Result<Nested, String>) {
        (
            toml::from_str::<Derived>(text).map_err(|e| e.to_string()),
            toml::from_str::<Nested>(text).map_err(|e| e.to_string()),
        )
    }

    #[test]
    fn reads_writes_and_refuses_as_the_flat_derive_does() {
        let (derived, nested) = both("limit_fail = 6.0\nsigma = 1e-6\n");
        let (derived, nested) = (derived.unwrap(), nested.unwrap());
        assert_eq!(nested.limit, Pair { warn: 3.0, fail: 6.0 });
        assert_eq!((nested.sigma, nested.not_a_key), (Some(1e-6), true));
        assert_eq!(
            serde_json::to_string(&nested).unwrap(),
            serde_json::to_string(&derived).unwrap()
        );
        let unset = Nested::default();
        assert_eq!(
            serde_json::to_string(&unset).unwrap(),
            serde_json::to_string(&Derived::default()).unwrap()
        );
        for bad in ["limit_wran = 1.0\n", "rate_hz = \"fast\"\n", "rate_hz = -1\n", "sigma = [1]\n"]
        {
            let (derived, nested) = both(bad);
            assert!(derived.is_err(), "{bad}");
            assert_eq!(derived.unwrap_err(), nested.unwrap_err(), "{bad}");
        }
        let json = |text: &str| {
            (
                serde_json::from_str::<Derived>(text).map_err(|e| e.to_string()),
                serde_json::from_str::<Nested>(text).map_err(|e| e.to_string()),
            )
        };
        for bad in ["{\"rate_hz\":1,\"rate_hz\":2}", "{\"x\":1}", "5"] {
            let (derived, nested) = json(bad);
            assert_eq!(derived.unwrap_err(), nested.unwrap_err(), "{bad}");
        }
    }
}

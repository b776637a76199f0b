//! Reading files written before a field moved out of a struct: [`take_fields`] deserialises a
//! struct with some fields taken out, and returns their values.
//!
//! Used for this crate's model files of version 1 (which held the recovery heuristic's
//! `successor_threshold` and `p_gen` in [`crate::FunnelParams`]) and by the `recovery` crate
//! for its parameters. Works with any self-describing format (RON, JSON).

use serde::Deserialize;
use serde::de::value::MapAccessDeserializer;
use serde::de::{DeserializeSeed, Deserializer, IntoDeserializer, MapAccess, Visitor};

/// Fields taken out of a struct: their names and values, in the order they were read.
pub type Taken = Vec<(&'static str, Scalar)>;

/// The value of a field taken out: a number or a bool, as the file wrote it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scalar {
    /// A number (integers read as `f64`).
    Number(f64),
    /// `true` or `false`.
    Bool(bool),
}

impl Scalar {
    /// The number.
    ///
    /// # Errors
    /// A bool, said with the field's name.
    pub fn number(self, field: &str) -> Result<f64, String> {
        match self {
            Scalar::Number(v) => Ok(v),
            Scalar::Bool(b) => Err(format!("`{field}`: {b} is not a number")),
        }
    }

    /// The number as a count from 0 to `max`.
    ///
    /// # Errors
    /// A bool, or a number that is not a whole number in that range, said with the field's
    /// name.
    pub fn whole(self, field: &str, max: usize) -> Result<usize, String> {
        let v = self.number(field)?;
        if v >= 0.0 && v.fract() == 0.0 && v <= max as f64 {
            Ok(v as usize)
        } else {
            Err(format!(
                "`{field}`: {v} is not a whole number from 0 to {max}"
            ))
        }
    }

    /// The bool.
    ///
    /// # Errors
    /// A number, said with the field's name.
    pub fn boolean(self, field: &str) -> Result<bool, String> {
        match self {
            Scalar::Bool(b) => Ok(b),
            Scalar::Number(v) => Err(format!("`{field}`: {v} is not true or false")),
        }
    }
}

impl<'de> Deserialize<'de> for Scalar {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ScalarVisitor)
    }
}

struct ScalarVisitor;

impl Visitor<'_> for ScalarVisitor {
    type Value = Scalar;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a number or a bool")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Scalar, E> {
        Ok(Scalar::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Scalar, E> {
        Ok(Scalar::Number(v as f64))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Scalar, E> {
        Ok(Scalar::Number(v as f64))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Scalar, E> {
        Ok(Scalar::Number(v))
    }
}

/// Where [`take_fields`] looks for the fields to take out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Within {
    /// In the struct being read itself.
    Top,
    /// In the struct held by this field of the struct being read.
    Field(&'static str),
    /// In the struct held by `field`, and also the fields named in `top` of the struct being
    /// read itself (both go into the one list of fields taken out).
    FieldAndTop {
        /// The field whose struct holds the keys.
        field: &'static str,
        /// The fields taken out of the struct being read itself.
        top: &'static [&'static str],
    },
}

/// Reads a `T` from the struct `d` holds (its RON struct name `name`, or `""` for none),
/// after taking out the number or bool fields named in `keys` found where `within` says. Returns the
/// `T` and the fields taken out; `T` never sees them, so a `deny_unknown_fields` type reads a
/// file that still holds them.
pub fn take_fields<'de, D, T>(
    d: D,
    name: &'static str,
    within: Within,
    keys: &'static [&'static str],
) -> Result<(T, Taken), D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let mut taken = Taken::new();
    let take = Take {
        keys,
        taken: &mut taken,
    };
    let seed = std::marker::PhantomData::<T>;
    let (field, top) = match within {
        Within::Top => {
            let value = StructSeed { name, seed, take }.deserialize(d)?;
            return Ok((value, taken));
        }
        Within::Field(field) => (field, &[][..]),
        Within::FieldAndTop { field, top } => (field, top),
    };
    let route = Route { field, take, top };
    let value = d.deserialize_struct(name, &[], RouteVisitor { seed, route })?;
    Ok((value, taken))
}

/// The names to take out and where their values go.
struct Take<'a> {
    keys: &'static [&'static str],
    taken: &'a mut Taken,
}

/// Deserialises a struct with `seed`, taking `take`'s keys out of it first.
struct StructSeed<'a, S> {
    name: &'static str,
    seed: S,
    take: Take<'a>,
}

impl<'de, S: DeserializeSeed<'de>> DeserializeSeed<'de> for StructSeed<'_, S> {
    type Value = S::Value;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<S::Value, D::Error> {
        let name = self.name;
        d.deserialize_struct(name, &[], self)
    }
}

impl<'de, S: DeserializeSeed<'de>> Visitor<'de> for StructSeed<'_, S> {
    type Value = S::Value;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a struct")
    }
    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<S::Value, A::Error> {
        let without = Without {
            map,
            take: self.take,
        };
        self.seed.deserialize(MapAccessDeserializer::new(without))
    }
}

/// A struct's fields without the ones `take` names, whose values it records.
struct Without<'a, A> {
    map: A,
    take: Take<'a>,
}

impl<'de, A: MapAccess<'de>> MapAccess<'de> for Without<'_, A> {
    type Error = A::Error;
    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, A::Error> {
        while let Some(key) = self.map.next_key::<String>()? {
            match self.take.keys.iter().find(|k| **k == key) {
                Some(k) => {
                    let v = self.map.next_value::<Scalar>()?;
                    self.take.taken.push((k, v));
                }
                None => return seed.deserialize(key.into_deserializer()).map(Some),
            }
        }
        Ok(None)
    }
    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, A::Error> {
        self.map.next_value_seed(seed)
    }
}

/// Reads the field `field` of a struct through [`StructSeed`], takes out the fields named in
/// `top`, and reads the others as they are.
struct Route<'a> {
    field: &'static str,
    take: Take<'a>,
    top: &'static [&'static str],
}

struct RouteVisitor<'a, S> {
    seed: S,
    route: Route<'a>,
}

impl<'de, S: DeserializeSeed<'de>> Visitor<'de> for RouteVisitor<'_, S> {
    type Value = S::Value;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a struct")
    }
    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<S::Value, A::Error> {
        let routed = Routed {
            map,
            route: self.route,
            in_field: false,
        };
        self.seed.deserialize(MapAccessDeserializer::new(routed))
    }
}

struct Routed<'a, A> {
    map: A,
    route: Route<'a>,
    in_field: bool,
}

impl<'de, A: MapAccess<'de>> MapAccess<'de> for Routed<'_, A> {
    type Error = A::Error;
    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, A::Error> {
        loop {
            let Some(key) = self.map.next_key::<String>()? else {
                return Ok(None);
            };
            if let Some(k) = self.route.top.iter().find(|k| **k == key) {
                let v = self.map.next_value::<Scalar>()?;
                self.route.take.taken.push((k, v));
                continue;
            }
            self.in_field = key == self.route.field;
            return seed.deserialize(key.into_deserializer()).map(Some);
        }
    }
    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, A::Error> {
        if !self.in_field {
            return self.map.next_value_seed(seed);
        }
        let take = Take {
            keys: self.route.take.keys,
            taken: self.route.take.taken,
        };
        self.map.next_value_seed(StructSeed {
            name: "",
            seed,
            take,
        })
    }
}

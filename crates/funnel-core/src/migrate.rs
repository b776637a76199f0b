//! Reading the files of older builds, in one place: every file a program of this workspace
//! writes and reads back carries a `format_version`; the reader takes the fields of older
//! versions out unparsed ([`take_fields`]) and upgrades the file step by step to the current
//! version; the writer writes every field. [`Retired`] checks a retired field's value.
//!
//! | file | version | what the next version changed | an older file reads |
//! |---|---|---|---|
//! | model ([`crate::FunnelModel::to_ron`]) | 1 | the parameters lost `successor_threshold` and `p_gen` (the recovery heuristic's) | without them |
//! | | 2 | every field written; version 2 builds left out `greedy_retry_values` when 0, `q_greedy` when none and `q_retries` when empty | them as 0, none, empty |
//! | | 3 | (current) | |
//!
//! The model steps are [`ModelParams::upgrade`]; the run-state, library and results-folder
//! steps are in the `recovery` crate's `formats` module, which uses [`retry_values_step`] for
//! the funnel parameters those files hold. Works with any self-describing format (RON, JSON).

use serde::de::value::MapAccessDeserializer;
use serde::de::{
    DeserializeSeed, Deserializer, EnumAccess, IntoDeserializer, MapAccess, VariantAccess, Visitor,
};
use serde::{Deserialize, Serialize};

use crate::FunnelParams;
use crate::params::MAX_RETRY_VALUES;

/// The name of `FunnelParams::greedy_retry_values` in files.
const RETRY_VALUES: &str = "greedy_retry_values";

/// `greedy_retry_values`, which older builds left out of their files when 0.
pub const RETRY_VALUES_KEY: Key = Key::scalar(RETRY_VALUES);

/// The step from files whose writers left `greedy_retry_values` out when 0 (model files up to
/// version 2, run states up to 4, results folders up to 0): the value taken out of the file
/// ([`RETRY_VALUES_KEY`]) where it has one, else 0 for such a file and the default for a file
/// that writes every field.
///
/// # Errors
/// A value that is not a whole number from 0 to 16, said with the field's name.
pub fn retry_values_step(
    params: &mut FunnelParams,
    taken: &Taken,
    every_field_written: bool,
) -> Result<(), String> {
    match taken.iter().find(|(k, _)| *k == RETRY_VALUES) {
        Some((_, v)) => params.greedy_retry_values = v.whole(RETRY_VALUES, MAX_RETRY_VALUES)?,
        None if !every_field_written => params.greedy_retry_values = 0,
        None => {}
    }
    Ok(())
}

/// The fields taken out of a model file's parameters: the two only version 1 held, and
/// [`RETRY_VALUES_KEY`].
const MODEL_TAKEN: &[Key] = &[
    Key::scalar("successor_threshold"),
    Key::scalar("p_gen"),
    RETRY_VALUES_KEY,
];

/// A model file's parameters as read, before [`ModelParams::upgrade`].
pub(crate) struct ModelParams {
    params: FunnelParams,
    taken: Taken,
}

impl ModelParams {
    /// The parameters as written by this build.
    pub(crate) fn current(params: FunnelParams) -> Self {
        Self {
            params,
            taken: Taken::new(),
        }
    }

    /// The parameters of a model file of format `version`, upgraded to the current one.
    ///
    /// # Errors
    /// A field only version 1 held in a later file, or a bad `greedy_retry_values`.
    pub(crate) fn upgrade(self, version: u32) -> Result<FunnelParams, String> {
        let Self { mut params, taken } = self;
        let version_1_only = taken.iter().find(|(k, _)| *k != RETRY_VALUES);
        if let (Some((field, _)), 2..) = (version_1_only, version) {
            return Err(format!(
                "`{field}` is not a model parameter (only version 1 files held it)"
            ));
        }
        retry_values_step(&mut params, &taken, version >= 3)?;
        Ok(params)
    }
}

impl Serialize for ModelParams {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.params.serialize(s)
    }
}

impl<'de> Deserialize<'de> for ModelParams {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let (params, taken) = take_fields(d, "FunnelParams", Within::Top, MODEL_TAKEN)?;
        Ok(Self { params, taken })
    }
}

/// Fields taken out of a struct: their names and values, in the order they were read.
pub type Taken = Vec<(&'static str, Scalar)>;

/// The value of a field taken out, as the file wrote it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scalar {
    /// A number (integers read as `f64`).
    Number(f64),
    /// `true` or `false`.
    Bool(bool),
    /// A unit enum variant of those its [`Key`] names.
    Word(&'static str),
    /// `None` (an `Option` left empty; `Some(x)` is read as `x`).
    Nothing,
}

impl std::fmt::Display for Scalar {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Scalar::Number(v) => write!(f, "{v}"),
            Scalar::Bool(b) => write!(f, "{b}"),
            Scalar::Word(w) => f.write_str(w),
            Scalar::Nothing => f.write_str("None"),
        }
    }
}

/// A field [`take_fields`] takes out: its name, and for an enum field the names of its unit
/// variants (empty for a number, a bool or an `Option` of one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Key {
    /// The field's name.
    pub name: &'static str,
    /// The unit variants an enum field may hold.
    pub words: &'static [&'static str],
}

impl Key {
    /// A number, bool or optional number field.
    pub const fn scalar(name: &'static str) -> Self {
        Self { name, words: &[] }
    }

    /// An enum field with these unit variants.
    pub const fn word(name: &'static str, words: &'static [&'static str]) -> Self {
        Self { name, words }
    }
}

/// A field that was retired (docs/DECISIONS.md says why): a file may still hold it with the
/// value the code now always uses, and is refused with any other value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Retired {
    /// The field, with the variants it could hold.
    pub key: Key,
    /// The value that is now fixed.
    pub kept: Scalar,
    /// The entry of docs/DECISIONS.md that says why, e.g. `section 20`.
    pub section: &'static str,
}

/// The last commit whose code had the retired fields and variants.
pub const LAST_COMMIT_WITH_RETIRED: &str = "689973c";

impl Retired {
    /// An enum field whose kept variant is `words[0]`.
    pub const fn word(
        name: &'static str,
        words: &'static [&'static str],
        section: &'static str,
    ) -> Self {
        Self {
            key: Key::word(name, words),
            kept: Scalar::Word(words[0]),
            section,
        }
    }

    /// A number, bool or optional field kept at `kept`.
    pub const fn scalar(name: &'static str, kept: Scalar, section: &'static str) -> Self {
        Self {
            key: Key::scalar(name),
            kept,
            section,
        }
    }

    /// `Ok` where `value` is the kept one.
    ///
    /// # Errors
    /// Any other value, with a message that names the field, the value, the decision and the
    /// last commit that could run it.
    pub fn check(&self, value: Scalar) -> Result<(), String> {
        if value == self.kept {
            return Ok(());
        }
        Err(retired_message(self.key.name, value, self.section))
    }
}

/// The message for a retired field or variant set to `value`, with the DECISIONS `section`
/// that says why.
pub fn retired_message(field: &str, value: impl std::fmt::Display, section: &str) -> String {
    format!(
        "`{field}: {value}` is no longer an option (docs/DECISIONS.md, {section}: measured and \
         not adopted, or fixed); commit {LAST_COMMIT_WITH_RETIRED} is the last that runs it"
    )
}

/// Checks the fields of `table` taken out of a file (others in `taken` are left alone).
///
/// # Errors
/// The first retired field whose value is not the kept one ([`Retired::check`]).
pub fn check_retired(table: &[Retired], taken: &Taken) -> Result<(), String> {
    for (name, value) in taken {
        if let Some(r) = table.iter().find(|r| r.key.name == *name) {
            r.check(*value)?;
        }
    }
    Ok(())
}

/// The keys of a table of retired fields.
pub const fn retired_keys<const N: usize>(table: [Retired; N]) -> [Key; N] {
    let mut keys = [Key::scalar(""); N];
    let mut i = 0;
    while i < N {
        keys[i] = table[i].key;
        i += 1;
    }
    keys
}

impl Scalar {
    /// The number.
    ///
    /// # Errors
    /// A bool, said with the field's name.
    pub fn number(self, field: &str) -> Result<f64, String> {
        match self {
            Scalar::Number(v) => Ok(v),
            other => Err(format!("`{field}`: {other} is not a number")),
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
}

impl<'de> Deserialize<'de> for Scalar {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ScalarVisitor)
    }
}

struct ScalarVisitor;

impl<'de> Visitor<'de> for ScalarVisitor {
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
    fn visit_none<E>(self) -> Result<Scalar, E> {
        Ok(Scalar::Nothing)
    }
    fn visit_unit<E>(self) -> Result<Scalar, E> {
        Ok(Scalar::Nothing)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Scalar, D::Error> {
        Scalar::deserialize(d)
    }
}

/// A variant's name, read as an identifier (RON writes it bare, JSON as a string).
struct Ident(String);

impl<'de> Deserialize<'de> for Ident {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_identifier(IdentVisitor)
    }
}

struct IdentVisitor;

impl Visitor<'_> for IdentVisitor {
    type Value = Ident;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a variant name")
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Ident, E> {
        Ok(Ident(v.to_owned()))
    }
}

/// Reads the value of `key`: a unit variant of its words, or a [`Scalar`] otherwise.
struct KeySeed(Key);

impl<'de> DeserializeSeed<'de> for KeySeed {
    type Value = Scalar;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Scalar, D::Error> {
        if self.0.words.is_empty() {
            Scalar::deserialize(d)
        } else {
            d.deserialize_enum("", self.0.words, WordVisitor(self.0))
        }
    }
}

struct WordVisitor(Key);

impl<'de> Visitor<'de> for WordVisitor {
    type Value = Scalar;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "one of {:?}", self.0.words)
    }
    fn visit_enum<A: EnumAccess<'de>>(self, data: A) -> Result<Scalar, A::Error> {
        let (Ident(name), variant) = data.variant()?;
        variant.unit_variant()?;
        self.visit_str(&name)
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Scalar, E> {
        match self.0.words.iter().find(|w| **w == v) {
            Some(w) => Ok(Scalar::Word(w)),
            None => Err(E::unknown_variant(v, self.0.words)),
        }
    }
}

/// Where [`take_fields`] looks for the fields to take out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Within {
    /// In the struct being read itself.
    Top,
    /// In the struct held by `field`, and also the fields named in `top` of the struct being
    /// read itself (both go into the one list of fields taken out).
    FieldAndTop {
        /// The field whose struct holds the keys.
        field: &'static str,
        /// The fields taken out of the struct being read itself.
        top: &'static [Key],
    },
}

/// Reads a `T` from the struct `d` holds (its RON struct name `name`, or `""` for none),
/// after taking out the fields named in `keys` found where `within` says. Returns the
/// `T` and the fields taken out; `T` never sees them, so a `deny_unknown_fields` type reads a
/// file that still holds them.
pub fn take_fields<'de, D, T>(
    d: D,
    name: &'static str,
    within: Within,
    keys: &'static [Key],
) -> Result<(T, Taken), D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let mut taken = Taken::new();
    let (field, top) = match within {
        Within::Top => (None, keys),
        Within::FieldAndTop { field, top } => (Some(field), top),
    };
    let route = Route {
        field,
        top,
        keys,
        taken: &mut taken,
    };
    let seed = std::marker::PhantomData::<T>;
    let value = StructSeed { name, seed, route }.deserialize(d)?;
    Ok((value, taken))
}

/// What to take out of a struct: the fields named in `top`, and, inside the struct held by
/// `field`, those named in `keys`; their values go to `taken`.
struct Route<'a> {
    field: Option<&'static str>,
    top: &'static [Key],
    keys: &'static [Key],
    taken: &'a mut Taken,
}

/// Deserialises a struct with `seed`, taking out what `route` names first.
struct StructSeed<'a, S> {
    name: &'static str,
    seed: S,
    route: Route<'a>,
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
        let routed = Routed {
            map,
            route: self.route,
            in_field: false,
        };
        self.seed.deserialize(MapAccessDeserializer::new(routed))
    }
}

/// A struct's fields without the ones its route takes out, whose values it records.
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
        while let Some(key) = self.map.next_key::<String>()? {
            if let Some(k) = self.route.top.iter().find(|k| k.name == key) {
                let v = self.map.next_value_seed(KeySeed(*k))?;
                self.route.taken.push((k.name, v));
                continue;
            }
            self.in_field = self.route.field == Some(key.as_str());
            return seed.deserialize(key.into_deserializer()).map(Some);
        }
        Ok(None)
    }
    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, A::Error> {
        if !self.in_field {
            return self.map.next_value_seed(seed);
        }
        let keys = self.route.keys;
        let route = Route {
            field: None,
            top: keys,
            keys,
            taken: self.route.taken,
        };
        self.map.next_value_seed(StructSeed {
            name: "",
            seed,
            route,
        })
    }
}

//! The scene file's names for closed sets of choices (samplers, light sampling, glossy
//! lights): each kind lists `(value, name)` pairs once, and these look them up.

/// The name of `value` in `all`.
pub fn name_in<T: PartialEq + Copy>(all: &[(T, &'static str)], value: T) -> &'static str {
    all.iter().find(|(v, _)| *v == value).map_or("", |(_, n)| n)
}

/// The value named `name` in `all`.
pub fn find_in<T: Copy>(all: &[(T, &'static str)], name: &str) -> Option<T> {
    all.iter().find(|(_, n)| *n == name).map(|(v, _)| *v)
}

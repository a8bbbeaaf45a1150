//! Branch-free float → integer helpers for values in `[0, 2^23)`: SSE2 has no vector floor and Rust's saturating
//! `as` casts do not vectorize there, so loops that use these instead compile to 4-wide SSE2. Shared by the
//! projection here and the histogram equalization of `lodo-depth`.

/// 2^23: adding it to a float in [0, 2^23) rounds that float to an integer.
pub const TWO_POW_23: f32 = 8_388_608.0;

/// `x.floor()` for `x` in `[0, 2^23)` by the add-and-subtract-2^23 rounding. Meaningless (but harmless) outside
/// that domain.
#[inline(always)]
pub fn floor_small(x: f32) -> f32 {
    let r = (x + TWO_POW_23) - TWO_POW_23;
    if r > x { r - 1.0 } else { r }
}

/// The integer value of an integer-valued float in `[0, 2^23)`, by its bits (a wrapping garbage value outside).
#[inline(always)]
pub fn small_to_u32(x: f32) -> u32 {
    (x + TWO_POW_23).to_bits().wrapping_sub(TWO_POW_23.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_and_integer_value_match_the_std_ones_on_their_domain() {
        for x in [0.0f32, 0.25, 0.5, 0.999_999, 1.0, 1.5, 2.5, 1023.75, 8_388_607.0, 4_194_303.5] {
            assert_eq!(floor_small(x), x.floor(), "{x}");
            assert_eq!(small_to_u32(floor_small(x)), x.floor() as u32, "{x}");
        }
    }
}

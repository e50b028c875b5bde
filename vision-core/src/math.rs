//! The float functions of vision-core: `libm` without `std`, the inherent methods with `std`.

/// `√x` (`f32`).
#[inline]
#[must_use]
pub fn sqrtf(x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrtf(x)
    }
}

/// `|x|` (`f32`).
#[inline]
#[must_use]
pub fn absf(x: f32) -> f32 {
    f32::from_bits(x.to_bits() & 0x7fff_ffff)
}

/// `√x` (`f64`).
#[cfg_attr(not(feature = "alloc"), allow(dead_code))]
#[inline]
#[must_use]
pub fn sqrt(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrt(x)
    }
}

/// `eˣ` (`f64`).
#[cfg_attr(not(feature = "alloc"), allow(dead_code))]
#[inline]
#[must_use]
pub fn exp(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.exp()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::exp(x)
    }
}

/// `ln x` (`f64`).
#[cfg_attr(not(feature = "alloc"), allow(dead_code))]
#[inline]
#[must_use]
pub fn ln(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.ln()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::log(x)
    }
}

/// `eˣ` (`f32`; only `fixation` needs it, behind `alloc`).
#[cfg(feature = "alloc")]
#[inline]
#[must_use]
pub fn expf(x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        x.exp()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::expf(x)
    }
}

/// `(sin x, cos x)` (`f32`; only `fixation` needs it, behind `alloc`).
#[cfg(feature = "alloc")]
#[inline]
#[must_use]
pub fn sin_cosf(x: f32) -> (f32, f32) {
    #[cfg(feature = "std")]
    {
        x.sin_cos()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sincosf(x)
    }
}

/// `⌈x⌉` (`f32`; only `fixation` needs it, behind `alloc`).
#[cfg(feature = "alloc")]
#[inline]
#[must_use]
pub fn ceilf(x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        x.ceil()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::ceilf(x)
    }
}

/// `x` rounded half away from zero (`f32`; `templates`, behind `alloc`).
#[cfg(feature = "alloc")]
#[inline]
#[must_use]
pub fn roundf(x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        x.round()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::roundf(x)
    }
}

/// The angle of `(x, y)` from +x, in `[-π, π]` (`f32`; `fixation`, behind `alloc`).
#[cfg(feature = "alloc")]
#[inline]
#[must_use]
pub fn atan2f(y: f32, x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        y.atan2(x)
    }
    #[cfg(not(feature = "std"))]
    {
        libm::atan2f(y, x)
    }
}

//! Layer and network shapes, and the encoded lengths they give.

use super::*;

/// One dense layer's size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LayerShape {
    /// Inputs per output.
    pub inputs: u32,
    /// Outputs.
    pub outputs: u32,
}

impl LayerShape {
    /// f32 values the layer stores: `outputs x inputs` weights and `outputs` biases.
    pub(super) fn values(self) -> Option<u64> {
        let o = u64::from(self.outputs);
        o.checked_mul(u64::from(self.inputs))?.checked_add(o)
    }
    pub(super) fn pair(self) -> [u32; 2] {
        [self.inputs, self.outputs]
    }
}

/// A network's three layer shapes (input to output) and activations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NetShape {
    /// Input to first hidden, first to second hidden, second hidden to output.
    pub layers: [LayerShape; 3],
    /// Activation of both hidden layers.
    pub hidden: Activation,
    /// Activation of the output layer.
    pub output: Activation,
}

/// A shape as u32, saturating (a size above u32::MAX can never match a blob's).
pub(super) fn size32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

pub(super) const fn layer_len(inputs: usize, outputs: usize) -> usize {
    outputs.saturating_mul(inputs).saturating_add(outputs)
}

pub(super) const fn payload_len<
    const O: usize,
    const H1: usize,
    const H2: usize,
    const P1: usize,
    const P2: usize,
>() -> usize {
    let stats = (2 * FEATURES + 2 * STATE).saturating_add(O.saturating_mul(2));
    let dynamics =
        layer_len(FEATURES, H1).saturating_add(layer_len(H1, H2)).saturating_add(layer_len(H2, STATE));
    let policy = layer_len(O, P1).saturating_add(layer_len(P1, P2)).saturating_add(layer_len(P2, ACTION));
    stats.saturating_add(dynamics).saturating_add(policy).saturating_mul(4)
}

/// Bytes of the blob of a `Controller<O, H1, H2, P1, P2>`: header, payload and payload CRC.
/// `EmbeddedController` (`<13, 64, 64, 32, 32>`): 26 600 bytes.
pub const fn encoded_len<
    const O: usize,
    const H1: usize,
    const H2: usize,
    const P1: usize,
    const P2: usize,
>() -> usize {
    HEADER_LEN.saturating_add(payload_len::<O, H1, H2, P1, P2>()).saturating_add(CRC_LEN)
}

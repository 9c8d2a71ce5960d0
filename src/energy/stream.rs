//! Power of a flight taken as it is flown, a stretch of rows at a time.
//!
//! A route with a parcel drop is one sortie whose payload changes on the way. The models read
//! the payload only pointwise (the TCNs in their dense layer after the causal convolutions, Liu
//! in each row's power), so the convolutions of a sortie need running once whatever its
//! segments, and each segment's power is the dense head at its payload over its rows. A stream
//! holds what the model needs of the rows before (a TCN's receptive field), so a flight of any
//! length is taken through in bounded memory.

use super::{EnergyError, EnergyModel, FeatureRow, FeatureSequence};
use std::ops::Range;

/// One stretch of a [`PowerStream::advance`]'s rows at one payload.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamPart {
    /// Rows of the advance, in its own indexing.
    pub rows: Range<usize>,
    /// The model's payload input, kg.
    pub payload_kg: f32,
}

/// A model's pass over one sequence after another, each taken in successive stretches.
pub trait PowerStream {
    /// Starts a new sequence (a sortie) in air of `density_kgpm3`: no row before it is seen.
    fn start(&mut self, density_kgpm3: f32);

    /// Takes the sequence's next `rows` and gives, for each of `parts` (stretches of `rows`,
    /// which may overlap), the power at its rows, W: what
    /// [`EnergyModel::predict_power_w`] gives at those rows for the whole sequence so far at
    /// the part's payload. A stretch that is not a whole number of [`Self::block_rows`] ends
    /// the sequence.
    fn advance(
        &mut self,
        rows: &[FeatureRow],
        parts: &[StreamPart],
    ) -> Result<Vec<Vec<f32>>, EnergyError>;

    /// The granularity of [`Self::advance`]'s stretches before the last one, rows.
    fn block_rows(&self) -> usize;
}

/// The stream of a model without one of its own: it keeps every row of the sequence and
/// evaluates the whole prefix at each part, which is [`EnergyModel::predict_power_w`] exactly
/// but costs the prefix again at every advance; fine for a sortie taken in one advance.
pub struct BufferedStream<'a, M: ?Sized> {
    model: &'a M,
    rows: Vec<FeatureRow>,
    density_kgpm3: f32,
}

impl<'a, M: EnergyModel + ?Sized> BufferedStream<'a, M> {
    pub fn new(model: &'a M) -> Self {
        Self {
            model,
            rows: Vec::new(),
            density_kgpm3: 0.0,
        }
    }
}

impl<M: EnergyModel + ?Sized> PowerStream for BufferedStream<'_, M> {
    fn start(&mut self, density_kgpm3: f32) {
        self.rows.clear();
        self.density_kgpm3 = density_kgpm3;
    }

    fn advance(
        &mut self,
        rows: &[FeatureRow],
        parts: &[StreamPart],
    ) -> Result<Vec<Vec<f32>>, EnergyError> {
        let offset = self.rows.len();
        self.rows.extend_from_slice(rows);
        let batch: Vec<FeatureSequence> = parts
            .iter()
            .map(|p| FeatureSequence {
                rows: self.rows[..offset + p.rows.end].to_vec(),
                density_kgpm3: self.density_kgpm3,
                payload_kg: p.payload_kg,
            })
            .collect();
        let powers = self.model.predict_power_w(&batch)?;
        Ok(powers
            .into_iter()
            .zip(parts)
            .map(|(p, part)| p[offset + part.rows.start..].to_vec())
            .collect())
    }

    fn block_rows(&self) -> usize {
        1
    }
}

/// The trapezoid energy of a power series given one value at a time: bit for bit
/// [`super::energy_kj`] of the whole series.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EnergySum {
    first: f32,
    last: f32,
    inner: f64,
    count: usize,
}

impl EnergySum {
    pub fn push(&mut self, power_w: f32) {
        match self.count {
            0 => self.first = power_w,
            1 => {}
            _ => self.inner += self.last as f64,
        }
        self.last = power_w;
        self.count += 1;
    }

    /// The energy so far at a sample period of `dt_s`, kJ.
    pub fn kj(&self, dt_s: f64) -> f64 {
        if self.count < 2 {
            return 0.0;
        }
        let ends = 0.5 * (self.first as f64 + self.last as f64);
        (self.inner + ends) * dt_s / 1000.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_sum_is_the_trapezoid_bit_for_bit() {
        let p: Vec<f32> = (0..1000)
            .map(|i| 150.0 + 40.0 * (i as f32 * 0.37).sin())
            .collect();
        for n in [0, 1, 2, 3, 17, 1000] {
            let mut sum = EnergySum::default();
            p[..n].iter().for_each(|&w| sum.push(w));
            assert_eq!(
                sum.kj(0.1).to_bits(),
                super::super::energy_kj(&p[..n], 0.1).to_bits(),
                "{n} values"
            );
        }
    }
}

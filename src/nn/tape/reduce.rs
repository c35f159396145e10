//! Reductions to a `1 x 1` node: the sum and the mean of all entries.

use super::{Buf, Op, Recorder, Rule, Sinks, Var, resolve};
use crate::nn::float::Float;

/// Sum of all entries: `1 x 1`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Sum {
    x: Var,
}

/// Mean of all entries: `1 x 1`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Mean {
    x: Var,
}

impl<T: Float> Recorder<'_, T> {
    /// Sum of all entries, as a `1 x 1` node.
    pub fn sum(&mut self, x: Var) -> Var {
        let ng = self.grad_flows(x);
        let i = self.push(Op::Sum(Sum { x }), 1, 1, ng);
        let (ops, values, params, out) = self.split(i);
        out[0] = resolve(ops, values, params, x).data.iter().sum();
        Var(i)
    }

    /// Mean of all entries, as a `1 x 1` node.
    pub fn mean(&mut self, x: Var) -> Var {
        let ng = self.grad_flows(x);
        let i = self.push(Op::Mean(Mean { x }), 1, 1, ng);
        let (ops, values, params, out) = self.split(i);
        let v = resolve(ops, values, params, x).data;
        out[0] = v.iter().sum::<T>() / T::from_usize(v.len().max(1));
        Var(i)
    }
}

impl<T: Float> Rule<T> for Sum {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let v = g.data[0];
        if let Some(gx) = s.target(self.x) {
            gx.zeroed().iter_mut().for_each(|d| *d += v);
        }
    }
}

impl<T: Float> Rule<T> for Mean {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        if let Some(gx) = s.target(self.x) {
            let d = gx.zeroed();
            let v = g.data[0] / T::from_usize(d.len().max(1));
            d.iter_mut().for_each(|x| *x += v);
        }
    }
}

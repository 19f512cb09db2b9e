//! The design sequence: design `i` (the values of every parameter) depends only on `i`, so a
//! sweep shards and resumes deterministically. Swept parameters come from a wsmap-sampler set
//! (grid, Sobol', Halton, random, a CSV list); derived ones are evaluated from them.

use evalexpr::{ContextWithMutableVariables, DefaultNumericTypes, HashMapContext, Node, Value};
use wsmap_sampler::{Axis, ExplicitList, Grid, GridAxis, Halton, Sampler, Sobol, UniformRandom};

use crate::spec::{DesignKind, Parameter, Source, Sweep};
use crate::SweepError;

/// Generates designs by index.
pub struct Designs {
    sampler: Sampler,
    /// Per parameter: its column in the sampler (swept) or its expression (derived).
    plan: Vec<Slot>,
    /// Grid points of a `values` list are its indices (rounded); sequences cover [0, n).
    grid: bool,
}

enum Slot {
    Range(usize),
    Values(usize, Vec<f64>),
    Derived(Node<DefaultNumericTypes>),
}

impl Designs {
    pub fn new(sweep: &Sweep) -> Result<Self, SweepError> {
        let bad = |message: String| SweepError::Input {
            file: sweep.file.clone(),
            message,
        };
        let swept: Vec<&Parameter> = sweep
            .parameters
            .iter()
            .filter(|p| !matches!(p.source, Source::Derived(_)))
            .collect();
        let mut plan = Vec::new();
        let mut col = 0;
        for p in &sweep.parameters {
            plan.push(match &p.source {
                Source::Derived(e) => Slot::Derived(
                    evalexpr::build_operator_tree(e).map_err(|err| bad(format!("{e:?}: {err}")))?,
                ),
                Source::Values(v) => {
                    col += 1;
                    Slot::Values(col - 1, v.clone())
                }
                _ => {
                    col += 1;
                    Slot::Range(col - 1)
                }
            });
        }
        let sampler_err = |source| SweepError::Sampler {
            file: sweep.file.clone(),
            source,
        };
        let axis = |p: &Parameter| match &p.source {
            Source::Range { lo, hi, .. } if lo == hi => Axis::fixed(p.name.clone(), *lo),
            Source::Range { lo, hi, .. } => Axis::new(p.name.clone(), *lo, *hi),
            // An index into the list: [0, n) for the sequences, n points for a grid.
            Source::Values(v) => Axis::new(p.name.clone(), 0.0, v.len() as f64),
            _ => Axis::new(p.name.clone(), 0.0, 1.0),
        };
        let sampler = match &sweep.designs {
            DesignKind::Grid => {
                let axes = swept
                    .iter()
                    .map(|p| match &p.source {
                        Source::Range { count, .. } => GridAxis::new(axis(p), *count),
                        Source::Values(v) if v.len() == 1 => {
                            GridAxis::new(Axis::fixed(p.name.clone(), 0.0), 1)
                        }
                        Source::Values(v) => GridAxis::new(
                            Axis::new(p.name.clone(), 0.0, (v.len() - 1) as f64),
                            v.len() as u64,
                        ),
                        _ => unreachable!("checked in spec"),
                    })
                    .collect();
                Sampler::Grid(Grid::new(axes).map_err(sampler_err)?)
            }
            DesignKind::Sobol { count, seed } => Sampler::Sobol(
                Sobol::new(swept.iter().map(|p| axis(p)).collect(), *count, *seed)
                    .map_err(sampler_err)?,
            ),
            DesignKind::Halton { count, seed } => Sampler::Halton(
                Halton::new(swept.iter().map(|p| axis(p)).collect(), *count, *seed)
                    .map_err(sampler_err)?,
            ),
            DesignKind::Random { count, seed } => Sampler::Random(
                UniformRandom::new(swept.iter().map(|p| axis(p)).collect(), *count, *seed)
                    .map_err(sampler_err)?,
            ),
            DesignKind::List(path) => {
                let list = ExplicitList::from_file(path, swept.len()).map_err(sampler_err)?;
                let names: Vec<&str> = swept.iter().map(|p| p.name.as_str()).collect();
                match list.header() {
                    Some(h) if h.iter().map(String::as_str).eq(names.iter().copied()) => {}
                    h => {
                        return Err(SweepError::Input {
                            file: path.clone(),
                            message: format!(
                                "the header must name the swept parameters in order: {} (got {})",
                                names.join(","),
                                h.map_or("no header".into(), |h| h.join(","))
                            ),
                        })
                    }
                }
                Sampler::List(list)
            }
        };
        let grid = sweep.designs == DesignKind::Grid;
        Ok(Self {
            sampler,
            plan,
            grid,
        })
    }

    pub fn len(&self) -> u64 {
        self.sampler.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The parameter values of design `i` (in the sweep's parameter order), or why a derived
    /// one cannot be computed.
    pub fn design(&self, i: u64, params: &[Parameter]) -> Result<Vec<f64>, String> {
        let mut raw = vec![0.0; self.sampler.dim()];
        self.sampler.fill(i, &mut raw);
        let mut out = Vec::with_capacity(self.plan.len());
        let mut ctx = HashMapContext::<DefaultNumericTypes>::new();
        for (slot, p) in self.plan.iter().zip(params) {
            let v = match slot {
                Slot::Range(c) => raw[*c],
                Slot::Values(c, vals) => {
                    let k = if self.grid {
                        raw[*c].round()
                    } else {
                        raw[*c].floor()
                    };
                    vals[(k.max(0.0) as usize).min(vals.len() - 1)]
                }
                Slot::Derived(tree) => {
                    let v = tree
                        .eval_number_with_context(&ctx)
                        .map_err(|e| format!("`{}`: {e}", p.name))?;
                    if !v.is_finite() {
                        return Err(format!("`{}` = {v:?} is not finite", p.name));
                    }
                    v
                }
            };
            ctx.set_value(p.name.clone(), Value::Float(v))
                .map_err(|e| format!("`{}`: {e}", p.name))?;
            out.push(v);
        }
        Ok(out)
    }
}

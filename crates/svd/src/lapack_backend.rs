//! [`SvdBackend`] on LAPACK's `dgesdd` / `dgesvd` (system OpenBLAS), behind the `lapack`
//! cargo feature.

use faer::{MatMut, MatRef};

// Links the system OpenBLAS, which provides the LAPACK symbols.
use openblas_src as _;

use crate::util::{all_finite, check_outputs, empty_case};
use crate::{MemStack, StackReq, SvdBackend, SvdError, Vectors};

/// Which LAPACK driver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LapackDriver {
    /// `dgesdd`: divide and conquer (both factors or none).
    Gesdd,
    /// `dgesvd`: bidiagonal QR (each factor independently).
    Gesvd,
}

/// LAPACK SVD through OpenBLAS.
///
/// Scratch: [`SvdBackend::scratch_req`] asks LAPACK for its optimal `lwork` with a workspace
/// query (`lwork = −1`; never less than the documented minimum, see `lwork_query`) and adds the column-major copy of `A` (LAPACK overwrites its input),
/// `s`, the U / Vᵀ buffers and `iwork`. A call hands LAPACK all the stack that is left after
/// those buffers as `work`, so no query runs per call, and a stack sized for the same shape and
/// vectors always suffices. Calls allocate nothing on the Rust side (OpenBLAS' own thread
/// setup happens once, at its first use).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LapackSvd {
    driver: LapackDriver,
}

impl LapackSvd {
    /// `dgesdd`, named `lapack-dgesdd`.
    pub const GESDD: LapackSvd = LapackSvd {
        driver: LapackDriver::Gesdd,
    };
    /// `dgesvd`, named `lapack-dgesvd`.
    pub const GESVD: LapackSvd = LapackSvd {
        driver: LapackDriver::Gesvd,
    };

    /// The driver in use.
    pub fn driver(&self) -> LapackDriver {
        self.driver
    }
}

/// Job characters and buffer shapes for one call.
#[derive(Clone, Copy, Debug)]
struct Job {
    jobu: u8,
    jobvt: u8,
    /// Leading dimension and column count of the U buffer.
    ldu: usize,
    ucols: usize,
    /// Leading dimension of the Vᵀ buffer (its column count is n).
    ldvt: usize,
}

fn job_char(v: Vectors) -> u8 {
    match v {
        Vectors::None => b'N',
        Vectors::Thin => b'S',
        Vectors::Full => b'A',
    }
}

impl LapackSvd {
    fn job(&self, m: usize, n: usize, u: Vectors, v: Vectors) -> Job {
        let k = m.min(n);
        // dgesdd computes both factors or neither (JOBZ), so take the larger request.
        let (u, v) = match self.driver {
            LapackDriver::Gesvd => (u, v),
            LapackDriver::Gesdd => {
                let both = match (u, v) {
                    (Vectors::Full, _) | (_, Vectors::Full) => Vectors::Full,
                    (Vectors::Thin, _) | (_, Vectors::Thin) => Vectors::Thin,
                    _ => Vectors::None,
                };
                (both, both)
            }
        };
        let ucols = match u {
            Vectors::None => 1,
            Vectors::Thin => k,
            Vectors::Full => m,
        };
        let ldvt = match v {
            Vectors::None => 1,
            Vectors::Thin => k,
            Vectors::Full => n,
        };
        Job {
            jobu: job_char(u),
            jobvt: job_char(v),
            ldu: if u == Vectors::None { 1 } else { m.max(1) },
            ucols,
            ldvt: ldvt.max(1),
        }
    }

    /// Calls the driver; `lwork = −1` makes it a workspace query (result in `work[0]`).
    #[allow(clippy::too_many_arguments)]
    fn call(
        &self,
        job: &Job,
        m: usize,
        n: usize,
        a: &mut [f64],
        s: &mut [f64],
        u: &mut [f64],
        vt: &mut [f64],
        work: &mut [f64],
        lwork: i32,
        iwork: &mut [i32],
    ) -> i32 {
        let mut info = 0;
        let (mi, ni) = (m as i32, n as i32);
        let lda = m.max(1) as i32;
        // SAFETY: every buffer is at least as large as LAPACK reads or writes for these
        // dimensions (sized by `buffers`), and LAPACK keeps no reference after returning.
        unsafe {
            match self.driver {
                LapackDriver::Gesdd => lapack::dgesdd(
                    job.jobu,
                    mi,
                    ni,
                    a,
                    lda,
                    s,
                    u,
                    job.ldu as i32,
                    vt,
                    job.ldvt as i32,
                    work,
                    lwork,
                    iwork,
                    &mut info,
                ),
                LapackDriver::Gesvd => lapack::dgesvd(
                    job.jobu,
                    job.jobvt,
                    mi,
                    ni,
                    a,
                    lda,
                    s,
                    u,
                    job.ldu as i32,
                    vt,
                    job.ldvt as i32,
                    work,
                    lwork,
                    &mut info,
                ),
            }
        }
        info
    }

    /// Lengths of the fixed buffers: (a, s, u, vt, iwork).
    fn buffers(job: &Job, m: usize, n: usize) -> (usize, usize, usize, usize, usize) {
        let k = m.min(n);
        (m * n, k, job.ldu * job.ucols, job.ldvt * n, 8 * k)
    }

    fn lwork_query(&self, job: &Job, m: usize, n: usize) -> usize {
        let (la, ls, lu, lvt, li) = Self::buffers(job, m, n);
        let mut a = vec![0.0; la.max(1)];
        let mut s = vec![0.0; ls.max(1)];
        let mut u = vec![0.0; lu.max(1)];
        let mut vt = vec![0.0; lvt.max(1)];
        let mut iwork = vec![0i32; li.max(1)];
        let mut work = [0.0f64];
        let info = self.call(
            job, m, n, &mut a, &mut s, &mut u, &mut vt, &mut work, -1, &mut iwork,
        );
        assert_eq!(info, 0, "LAPACK workspace query failed");
        // Never below the documented minimum: Debian's OpenBLAS 0.3.21 answers the dgesdd
        // query for JOBZ = 'S'/'A' at 36 × 42 with 4140, then rejects that LWORK (its minimum
        // is 4·36² + 7·36 = 5436).
        (work[0] as usize).max(self.min_lwork(job, m, n))
    }

    /// Minimum LWORK as documented in LAPACK 3.12.
    fn min_lwork(&self, job: &Job, m: usize, n: usize) -> usize {
        let (mn, mx) = (m.min(n), m.max(n));
        let w = match (self.driver, job.jobu) {
            (LapackDriver::Gesdd, b'N') => 3 * mn + mx.max(7 * mn),
            (LapackDriver::Gesdd, b'S') => 4 * mn * mn + 7 * mn,
            (LapackDriver::Gesdd, _) => 4 * mn * mn + 6 * mn + mx,
            (LapackDriver::Gesvd, _) => (3 * mn + mx).max(5 * mn),
        };
        w.max(1)
    }
}

impl SvdBackend for LapackSvd {
    fn name(&self) -> &'static str {
        match self.driver {
            LapackDriver::Gesdd => "lapack-dgesdd",
            LapackDriver::Gesvd => "lapack-dgesvd",
        }
    }

    /// Runs a LAPACK workspace query (allocates a little, once per sizing).
    fn scratch_req(&self, m: usize, n: usize, u: Vectors, v: Vectors) -> StackReq {
        if m.min(n) == 0 {
            return StackReq::EMPTY;
        }
        let job = self.job(m, n, u, v);
        let (la, ls, lu, lvt, li) = Self::buffers(&job, m, n);
        let lwork = self.lwork_query(&job, m, n);
        StackReq::new::<f64>(la + ls + lu + lvt)
            .and(StackReq::new::<i32>(li))
            .and(StackReq::new::<f64>(lwork))
    }

    fn svd(
        &self,
        a: MatRef<'_, f64>,
        s: &mut [f64],
        u: Option<MatMut<'_, f64>>,
        v: Option<MatMut<'_, f64>>,
        stack: &mut MemStack,
    ) -> Result<(), SvdError> {
        let (m, n) = a.shape();
        let k = m.min(n);
        let (cu, cv) = check_outputs(m, n, s, u.as_ref(), v.as_ref())?;
        if k == 0 {
            empty_case(u, v);
            return Ok(());
        }
        if !all_finite(a) {
            return Err(SvdError::NonFinite);
        }
        let job = self.job(m, n, cu, cv);
        let (la, ls, lu, lvt, li) = Self::buffers(&job, m, n);
        let short = || SvdError::Shape("stack smaller than scratch_req for these outputs");
        let fixed = StackReq::new::<f64>(la + ls + lu + lvt).and(StackReq::new::<i32>(li));
        if !stack.can_hold(fixed) {
            return Err(short());
        }
        let (mut fbuf, stack) = stack.make_with(la + ls + lu + lvt, |_| 0.0f64);
        let (mut iwork, stack) = stack.make_with(li, |_| 0i32);
        // Everything left is LAPACK's work array (alignment slack subtracted).
        let avail = stack
            .len_bytes()
            .saturating_sub(std::mem::align_of::<f64>())
            / 8;
        if avail == 0 {
            return Err(short());
        }
        let (mut work, _) = stack.make_with(avail, |_| 0.0f64);
        let (abuf, rest) = fbuf.split_at_mut(la);
        let (sbuf, rest) = rest.split_at_mut(ls);
        let (ubuf, vtbuf) = rest.split_at_mut(lu);
        for j in 0..n {
            for i in 0..m {
                abuf[j * m + i] = a[(i, j)];
            }
        }
        let lwork = avail.min(i32::MAX as usize) as i32;
        let info = self.call(
            &job, m, n, abuf, sbuf, ubuf, vtbuf, &mut work, lwork, &mut iwork,
        );
        match info {
            0 => {}
            i if i > 0 => return Err(SvdError::NoConvergence { m, n }),
            // Argument 12 (dgesdd) / 13 (dgesvd) is lwork: the stack was sized for less.
            -12 | -13 => return Err(short()),
            _ => return Err(SvdError::Shape("LAPACK rejected an argument")),
        }
        s[..k].copy_from_slice(sbuf);
        if let Some(mut u) = u {
            for j in 0..u.ncols() {
                for i in 0..m {
                    u[(i, j)] = ubuf[j * job.ldu + i];
                }
            }
        }
        if let Some(mut v) = v {
            // V = (Vᵀ)ᵀ: v[(i, j)] = vt[(j, i)].
            for j in 0..v.ncols() {
                for i in 0..n {
                    v[(i, j)] = vtbuf[i * job.ldvt + j];
                }
            }
        }
        Ok(())
    }
}

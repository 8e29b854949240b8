"""Models learned from demonstrations: no simulator, no controller (docs/architecture.md,
models layer)."""

from compliant.models.dmp import DMP, QuaternionDMP
from compliant.models.gmm import GMM
from compliant.models.gmr import GMR
from compliant.models.lpvds import LPVDS
from compliant.models.seds import SEDS
from compliant.models.tpgmm import TPGMM
from compliant.models.tphsmm import TPHSMM

#: The stable dynamical systems ẋ = Σ_k h_k(x) A_k (x − x*) that the stiffness skill runs
#: (the same gate, A_k, target and Eq. 16 covariances: ``means_[:, :d]``,
#: ``covariances_[:, :d, :d]``, ``A_``, ``target_``, ``position_covariances_``).
STABLE_DS = (SEDS, LPVDS)

__all__ = ["DMP", "GMM", "GMR", "LPVDS", "SEDS", "STABLE_DS", "TPGMM", "TPHSMM", "QuaternionDMP"]

"""Models learned from data: bases, EDMD (with recursive least squares), the affine
:class:`~mpc_koopman.models.linear.LinearModel` read from it, and the lifted predictor.

- :mod:`.basis`: the observables (``Linear``, ``Polynomial``, ``RBF``) and their Jacobians;
- :mod:`.edmd`: the Koopman operator on the joint state [x, u] (:class:`EDMD`,
  :class:`KoopmanModel`), ``partial_fit`` as RLS with optional forgetting;
- :mod:`.linear`: x+ = A x + B u + c and its file format;
- :mod:`.lifted`: the Korda-Mezic predictor (the state lifted, the input linear);
- :mod:`.fit`: :func:`fit_model`, which model a ``form`` means (joint, lifted, ltv).
"""

from mpc_koopman.models import basis
from mpc_koopman.models.edmd import EDMD, KoopmanModel
from mpc_koopman.models.fit import MODEL_FORMS, fit_model
from mpc_koopman.models.lifted import LiftedModel, fit_lifted
from mpc_koopman.models.linear import LinearModel

__all__ = ["basis", "EDMD", "KoopmanModel", "LinearModel", "LiftedModel", "fit_lifted",
           "fit_model", "MODEL_FORMS"]

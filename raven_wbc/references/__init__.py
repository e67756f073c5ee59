"""References: what feeds a controller's tasks, one module per behaviour.

:mod:`raven_wbc.references.base` declares the protocol (:class:`Reference`);
:mod:`raven_wbc.references.balance` holds standing balance and the vertical jump. A robot
package may ship behaviours of its own beside its model.
"""

from raven_wbc.references.base import FunctionReference, Reference, as_reference

__all__ = ["FunctionReference", "Reference", "as_reference"]

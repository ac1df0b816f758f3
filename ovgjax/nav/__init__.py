"""Navigation policies behind one interface (``ovgjax.nav.policy.Policy``)."""

from ovgjax.nav.oracle import OracleInputs, OracleState, make_oracle_policy
from ovgjax.nav.policy import Policy

__all__ = ["OracleInputs", "OracleState", "Policy", "make_oracle_policy"]

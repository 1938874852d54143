"""Pyomo -> compiled NLP (exact sparse derivatives via CasADi) and the cyipopt driver."""

from avoidopt.nlp.compile import CompiledNLP, compile_model
from avoidopt.nlp.ipopt import DEFAULT_OPTIONS, IpoptResult, load_into_model, solve_nlp
from avoidopt.nlp.status import IPOPT_STATUS, Termination, from_ipopt

__all__ = [
    "DEFAULT_OPTIONS",
    "IPOPT_STATUS",
    "Termination",
    "CompiledNLP",
    "IpoptResult",
    "compile_model",
    "from_ipopt",
    "load_into_model",
    "solve_nlp",
]

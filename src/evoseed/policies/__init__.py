"""Policy networks in evorobotpy's flat parameter layout (docs/networks.md).

``codes`` (architecture and activation codes, numpy-free), ``networks`` (the readable reference
and the one registry of architectures), ``compiled`` (the numba policy step the rollouts call),
``ini_policy`` (:func:`from_ini`: a config file's network stepped one observation at a time, compiled).
The network classes load on first use, so that ``evoseed.policies.codes`` stays light.
"""

_NETWORKS = ("ARCHITECTURES", "FeedForward", "FullyRecurrent", "LSTM", "Network", "Recurrent", "make_network",
             "policy_from_config")
_INI_POLICY = ("IniPolicy", "from_ini")


def __getattr__(name):
    if name in _NETWORKS:
        from evoseed.policies import networks

        return getattr(networks, name)
    if name in _INI_POLICY:
        from evoseed.policies import ini_policy

        return getattr(ini_policy, name)
    raise AttributeError(f"module 'evoseed.policies' has no attribute {name!r}")


__all__ = list(_NETWORKS + _INI_POLICY)

"""Domains of rce-bench: importing this package registers every domain in DOMAINS."""
from bench.domains.base import (DOMAINS, Domain, build_domain, domain_of, table_domains,  # noqa: F401
                                table_of)
from bench.domains import arm, cartpole, pendulum, planar  # noqa: F401  (register each name)

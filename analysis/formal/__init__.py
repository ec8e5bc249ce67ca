"""Formal checks: signal temporal logic specifications of the seed's claims (:mod:`.stl`) and
z3 proofs of the Section 4.2 lemmas (:mod:`.proofs`).
"""

"""The papers' experiments on the simulated head: the vergence step response (Hansen &
Sommer Fig. 8), the linear unit (Interaction Range §III, Table I), and their figures."""

"""Differentiable predictive control (Salter et al.), written directly in torch.

Modules: ``models`` (stacked MLPs, RK4 NODE), ``objective`` (paper loss, closed loop),
``schedule``/``data``/``dataset`` (training data from the home simulator), ``fit``/
``pipeline``/``train`` (`gridhvac train dpc`), ``store`` (shipped weights + cards),
``agent`` (:class:`~gridhvac_env.agents.dpc.agent.DPCAgent`), ``evaluate``/``closedloop``/
``report``/``figures`` (`gridhvac dpc report`). Nothing is imported here, so importing the
package is cheap.
"""

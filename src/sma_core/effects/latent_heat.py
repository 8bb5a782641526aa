"""latent_heat: heat of transformation m_w dH dxi/dt in the heat balance (eq. 5)."""

from .base import Effect, Parameter, Signature


class LatentHeat(Effect):
    name = "latent_heat"
    story = ("the wire absorbs heat as it turns to austenite and releases it as it turns back, "
             "so heating and cooling slow down inside the transformation band")
    parameters = (
        Parameter("delta_H", 24.2e3, 0.0, 40e3, "J/kg",
                  "latent heat of transformation; 24.2 J/g for Flexinol (Romano & Tannuri 2009)",
                  null=0.0),
    )
    signature = Signature(
        link="temperature", channels=("T_a", "T_b"), regimes=("inside_band",),
        text="the measured temperature rises and falls more slowly than the model inside the "
             "transformation band, and the error changes sign with dT/dt")

    @staticmethod
    def heat_capacity(mc, dxi_dT, m_w, s, p):
        # m_w c_p dT/dt = Q + m_w dH dxi/dt with xi = xi(T):  (m_w c_p - m_w dH dxi/dT) dT/dt = Q
        return mc - m_w * p[0] * dxi_dT

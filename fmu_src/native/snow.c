/*
 * snow.c -- see snow.h.
 */
#include "snow.h"

void snowParameters(ModelInstance *comp, skc_params *par)
{
    const double *r = M(real);
    par->H = r[SLOT_H];
    par->p_star = r[SLOT_P_STAR];
    par->mu = r[SLOT_MU];
    par->v_star = r[SLOT_V_STAR];
    par->v_mu = V_MU;
    par->e1_ratio = r[SLOT_E1_RATIO];
    par->e2_ratio = r[SLOT_E2_RATIO];
    par->c_n = r[SLOT_C_N];
    par->grad = 0.0;
    par->y0 = 0.0;
    par->step_rel = 0.0;
    par->step_y = 0.0;
    par->step_width = STEP_WIDTH;
    par->law = M(ints)[SLOT_LAW];
    par->form = 0;
    par->memory = NULL;
}

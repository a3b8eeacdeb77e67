/*
 * snow.h -- the contact kernel's parameters from an FMU's snow parameters, shared by the FMUs
 * that evaluate the contact (the contact FMU, the Sledge's settling). Their variable tables
 * name the snow parameters alike (variables.h: SLOT_H .. SLOT_C_N, SLOT_LAW, V_MU, STEP_WIDTH).
 */
#ifndef SNOW_H
#define SNOW_H

#include "model.h"
#include "ski_contact.h"

/* skc_params of the FMU's snow parameters, as ski_fmu.contact.ContactModel makes them; the
 * snow variation along the slope (a model extension of ski_fmu.effects) is not exposed by the
 * FMUs and stays off, and the memory is NULL (the frontal rule: the caller sets its own) */
void snowParameters(ModelInstance *comp, skc_params *par);

#endif /* SNOW_H */

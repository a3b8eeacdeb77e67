/*
 * storage.c -- the variables' values by value reference, shared by every native FMU (see
 * model.h): every model keeps them in its ModelData's real / ints / strings arrays at the slots
 * of the generated table (variables.h), the time aside (the instance's). A model is told when
 * the start values were set and when a String changed (startValuesSet, stringChanged in its
 * model.c), e.g. to read a file named by it again.
 */
#include <stdio.h>
#include <string.h>

#include "model.h"

void setStartValues(ModelInstance *comp)
{
    int i;
    memcpy(M(real), FLOAT64_START, sizeof M(real));
    memcpy(M(ints), INT_START, sizeof M(ints));
    for (i = 0; i < N_STRING_SLOTS; i++)
        snprintf(M(strings)[i], STRING_MAX_LEN, "%s", STRING_START[i]);
    comp->isDirtyValues = true;
    startValuesSet(comp);
}

void getFloat64(ModelInstance *comp, const unsigned int vr[], size_t nvr, double value[])
{
    size_t i;
    for (i = 0; i < nvr; i++)
        value[i] = vr[i] == vr_time ? comp->time : M(real)[VARIABLES[vr[i]].slot];
}

void setFloat64(ModelInstance *comp, const unsigned int vr[], size_t nvr, const double value[])
{
    size_t i;
    for (i = 0; i < nvr; i++)
        M(real)[VARIABLES[vr[i]].slot] = value[i];
}

int getInt(ModelInstance *comp, unsigned int vr)
{
    return M(ints)[VARIABLES[vr].slot];
}

void setInt(ModelInstance *comp, unsigned int vr, int value)
{
    M(ints)[VARIABLES[vr].slot] = value;
}

const char *getString(ModelInstance *comp, unsigned int vr)
{
    return M(strings)[VARIABLES[vr].slot];
}

void setString(ModelInstance *comp, unsigned int vr, const char *value)
{
    char *dest = M(strings)[VARIABLES[vr].slot];
    if (strcmp(dest, value) != 0) {      /* the same value again changes nothing */
        snprintf(dest, STRING_MAX_LEN, "%s", value);
        stringChanged(comp, vr);
    }
}

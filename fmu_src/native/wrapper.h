/*
 * wrapper.h -- what the two API files fmi2Functions.c and fmi3Functions.c share: the modes in
 * which each call is allowed, and the macros that begin a call, fold the status of what it
 * calls into its own and end it. Written once here so that the two versions' state machines
 * cannot drift apart; the work itself is in cosimulation.c (see model.h).
 *
 * The including file defines, before it uses the macros:
 *   FMI_STATUS    its status type (fmi2Status, fmi3Status: the values of Status)
 *   FMI_INSTANCE  the name of its functions' instance parameter (c, instance)
 */
#ifndef WRAPPER_H
#define WRAPPER_H

#include "model.h"

/* The modes in which each function may be called (FMI 2.0.4 sections 3.2.3 and 4.2.4, FMI 3.0
 * sections 4 and 5): for an FMU without states, events or clocks the two versions agree. */
#define ALIVE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode \
               | Terminated | ErrorState)
#define RUNNING (EventMode | ContinuousTimeMode | StepMode)
#define MASK_GET (InitializationMode | RUNNING | Terminated | ErrorState)
#define MASK_SET_FLOAT (Instantiated | InitializationMode | RUNNING)
#define MASK_SET_OTHER (Instantiated | InitializationMode | EventMode | StepMode)
#define MASK_GET_STATE (Instantiated | InitializationMode | RUNNING | Terminated)
#define MASK_DERIVATIVE (InitializationMode | RUNNING | Terminated)
/* terminate is accepted after an error too, so that a host's clean-up does not fail */
#define MASK_TERMINATE (RUNNING | ErrorState)
#define MASK_ME_QUERY (InitializationMode | RUNNING | Terminated)

/* The start of every API function: `comp`, the instance, if it exists and may make this call
 * now, and `status`, the call's result so far; else the function returns Error, and the message
 * names the function by its own name (__func__). The mode test is inline: it runs on every
 * call, and FMPy's container FMU makes one call per connected value. */
#define BEGIN_FUNCTION(MASK) BEGIN_NAMED(__func__, MASK)

/* the same for a helper that checks on behalf of the API function named F */
#define BEGIN_NAMED(F, MASK)                                                                   \
    Status status = OK;                                                                        \
    ModelInstance *comp = (ModelInstance *)(FMI_INSTANCE);                                     \
    if (comp == NULL || (!((int)comp->state & (MASK)) && !allowedState(comp, (MASK), (F))))    \
        return (FMI_STATUS)Error;

/* a function of one interface only: also an Error for an instance of the other */
#define BEGIN_INTERFACE(TYPE, MASK)                                                            \
    BEGIN_FUNCTION(MASK)                                                                       \
    if (!allowedInterface(comp, (TYPE), __func__))                                             \
        return (FMI_STATUS)Error;

/* The status of a sub-call folded into the call's: the worse of the two. From Discard on the
 * call ends there, with that status (what failed has logged why). */
#define CALL(SUBCALL)                                                                          \
    do {                                                                                       \
        const Status subStatus = (SUBCALL);                                                    \
        if (subStatus > status)                                                                \
            status = subStatus;                                                                \
        if (status > Warning)                                                                  \
            return (FMI_STATUS)status;                                                         \
    } while (0)

#define END_FUNCTION() return (FMI_STATUS)status;

/* The body of the functions of continuous states and event indicators (Model Exchange): this
 * FMU has none of either, so only a count of 0 is right. */
#define NO_STATES(N)                                                                           \
    BEGIN_INTERFACE(ModelExchange, MASK_ME_QUERY)                                              \
    if ((N) != 0)                                                                              \
        CALL(failWith(comp, __func__, "this FMU has no continuous states or event indicators " \
                      "(n = %lu, expected 0)", (unsigned long)(N)));                           \
    END_FUNCTION()

#endif /* WRAPPER_H */

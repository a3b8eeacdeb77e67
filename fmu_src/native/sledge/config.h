/*
 * config.h -- identity, capabilities and data of the native Sledge FMU (FMI 2.0 Sledge.fmu):
 * the paper's sledge on two segmented skis, a MuJoCo model stepped by the engine's own C step
 * (ski_fmu/csrc/ski_engine.c, ske_cosim_step), snow loads in, segment poses and velocities out.
 *
 * The variables are generated into variables.h / variables.c by fmu_src/native/build.py from
 * the one variable table fmu_src/variables.py (sledge_variables), with modelDescription.xml.
 * MuJoCo's C library is not linked: model.c loads the copy in the FMU's binaries folder
 * (libmujoco.so.*, beside this FMU's own binary) with dlopen and takes the functions it calls
 * from it, so that a host without MuJoCo gets a message, not a loader error.
 */
#ifndef CONFIG_H
#define CONFIG_H

#include <stdbool.h>
#include <stddef.h>

#include "variables.h"

#define MODEL_IDENTIFIER Sledge

/* Capabilities (build.py reads these lines for modelDescription.xml): Co-Simulation only (the
 * multibody step is an explicit MuJoCo step with the loads held, not a set of ODEs a Model
 * Exchange host could integrate), and a step of its own (stepModel, model.c) */
#define CO_SIMULATION
#define MODEL_STEP

#define N_SKIS 2
#define STRING_MAX_LEN 4096      /* ski_left / ski_right / sledge: a name or a path */

/* All that an FMU state holds besides the mode, the time and the multibody state (the
 * discrete-state bytes, model.c): plain data without pointers. */
typedef struct {
    double real[N_FLOAT64_SLOTS];            /* Float64 variables by slot (variables.h): the
                                                loads, poses and outputs in ske_cosim's layouts */
    int ints[N_INT_SLOTS];                   /* law, n_sub, actuated */
    char strings[N_STRING_SLOTS][STRING_MAX_LEN];   /* ski_left, ski_right, sledge */
} ModelData;

/* The MuJoCo model and data, the engine and what was built from (model.c); rebuilt when a
 * parameter that builds the sledge changes. Not part of an FMU state: the state holds the
 * configuration's index and the multibody state, and a restore loads the model if needed. */
typedef struct SledgePhysics SledgePhysics;
typedef struct {
    SledgePhysics *p;                        /* NULL until the first initialisation */
} ModelPhysics;

/* unused: the multibody state is kept in ModelPhysics and saved by the discrete-state hooks */
typedef struct {
    int unused;
} ModelDiscrete;

#endif /* CONFIG_H */

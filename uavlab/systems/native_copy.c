/* Copies of float64 blocks for uavlab/systems/native.py's GroupWriter: spec holds
 * k triples (source address, destination address, count), as int64. */
#include <stdint.h>
#include <string.h>

void copy_blocks(const int64_t *spec, int k)
{
    int i;
    for (i = 0; i < k; i++)
        memcpy((double *)(intptr_t)spec[3 * i + 1],
               (const double *)(intptr_t)spec[3 * i],
               (size_t)spec[3 * i + 2] * sizeof(double));
}

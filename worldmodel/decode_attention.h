#pragma once
// Attention of one decoded token over a long K/V cache, streaming the cache rows in order.
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

// q: the token's queries [heads * head_dim]; attends to rows [0, keys) of k/v and, when
// memory_k is given, to every row of memory_k/memory_v first; grouped-query heads
// (kv_heads divides heads); writes out [heads * head_dim]. The result is the same for any
// thread count.
void decode_attention(const float* q, const RowMatrix& k, const RowMatrix& v, int keys, const RowMatrix* memory_k,
                      const RowMatrix* memory_v, int heads, int kv_heads, float* out);

}  // namespace uniwm::worldmodel

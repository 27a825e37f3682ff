//! Undirected communication graphs: Erdős–Rényi G(n, p) redrawn until connected, diameters.

use rand::Rng;
use std::collections::VecDeque;
use thiserror::Error;

/// An undirected simple graph as sorted adjacency lists.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Graph {
    neighbours: Vec<Vec<u32>>,
}

/// Why an adjacency matrix or a drawn graph cannot serve.
#[derive(Debug, Error, PartialEq)]
pub enum GraphError {
    /// A row of the wrong length.
    #[error("adjacency must be square: row {row} has {len} entries, expected {n}")]
    NotSquare {
        /// The row.
        row: usize,
        /// Its length.
        len: usize,
        /// The number of rows.
        n: usize,
    },
    /// An edge in one direction only.
    #[error("adjacency[{i}][{j}] = {value} but adjacency[{j}][{i}] = {mirror}: the graph must be undirected")]
    Asymmetric {
        /// Its row.
        i: usize,
        /// Its column.
        j: usize,
        /// The entry.
        value: u8,
        /// The entry at [j][i].
        mirror: u8,
    },
    /// An entry other than 0 or 1.
    #[error("adjacency[{i}][{j}] = {value}: entries must be 0 or 1")]
    NotBinary {
        /// Its row.
        i: usize,
        /// Its column.
        j: usize,
        /// The entry.
        value: u8,
    },
    /// An agent linked to itself.
    #[error("adjacency[{i}][{i}] = 1: an agent cannot be its own neighbour")]
    SelfLoop {
        /// The agent.
        i: usize,
    },
    /// Some agents cannot be reached from agent 0.
    #[error("the graph is not connected: agent {unreached} cannot be reached from agent 0")]
    Disconnected {
        /// How many.
        unreached: usize,
    },
    /// No connected graph in the draws allowed.
    #[error("G(n = {n}, p = {p}) was not connected in {attempts} draws; raise `p` or lower `agents`")]
    NeverConnected {
        /// Agents.
        n: usize,
        /// The edge probability.
        p: f64,
        /// The draws made.
        attempts: u32,
    },
}

/// How many draws `erdos_renyi_connected` makes before it gives up.
pub const MAX_DRAWS: u32 = 10_000;

impl Graph {
    /// The graph of a symmetric 0/1 adjacency matrix with a zero diagonal, connected.
    pub fn from_adjacency(adjacency: &[Vec<u8>]) -> Result<Graph, GraphError> {
        let n = adjacency.len();
        for (i, row) in adjacency.iter().enumerate() {
            if row.len() != n {
                return Err(GraphError::NotSquare { row: i, len: row.len(), n });
            }
        }
        let mut neighbours = vec![Vec::new(); n];
        for i in 0..n {
            for j in 0..n {
                let value = adjacency[i][j];
                if value > 1 {
                    return Err(GraphError::NotBinary { i, j, value });
                }
                if value != adjacency[j][i] {
                    return Err(GraphError::Asymmetric { i, j, value, mirror: adjacency[j][i] });
                }
                if value == 1 {
                    if i == j {
                        return Err(GraphError::SelfLoop { i });
                    }
                    neighbours[i].push(j as u32);
                }
            }
        }
        let graph = Graph { neighbours };
        graph.check_connected()?;
        Ok(graph)
    }

    /// One G(n, p) draw: each of the n(n-1)/2 pairs, in order (0,1), (0,2), ..., is an edge
    /// with probability p.
    pub fn erdos_renyi<R: Rng>(n: usize, p: f64, rng: &mut R) -> Graph {
        let mut neighbours = vec![Vec::new(); n];
        for i in 0..n {
            for j in (i + 1)..n {
                if rng.random::<f64>() < p {
                    neighbours[i].push(j as u32);
                    neighbours[j].push(i as u32);
                }
            }
        }
        for list in &mut neighbours {
            list.sort_unstable();
        }
        Graph { neighbours }
    }

    /// G(n, p) redrawn until connected, at most `MAX_DRAWS` times.
    pub fn erdos_renyi_connected<R: Rng>(n: usize, p: f64, rng: &mut R) -> Result<Graph, GraphError> {
        for _ in 0..MAX_DRAWS {
            let graph = Graph::erdos_renyi(n, p, rng);
            if graph.check_connected().is_ok() {
                return Ok(graph);
            }
        }
        Err(GraphError::NeverConnected { n, p, attempts: MAX_DRAWS })
    }

    /// The number of agents.
    pub fn len(&self) -> usize {
        self.neighbours.len()
    }

    /// Whether it has no agents.
    pub fn is_empty(&self) -> bool {
        self.neighbours.is_empty()
    }

    /// Neighbours of `i` in ascending order.
    pub fn neighbours(&self, i: usize) -> &[u32] {
        &self.neighbours[i]
    }

    /// Agent `i`'s number of neighbours.
    pub fn degree(&self, i: usize) -> usize {
        self.neighbours[i].len()
    }

    /// The largest degree.
    pub fn max_degree(&self) -> usize {
        self.neighbours.iter().map(Vec::len).max().unwrap_or(0)
    }

    /// The number of undirected edges.
    pub fn edge_count(&self) -> usize {
        self.neighbours.iter().map(Vec::len).sum::<usize>() / 2
    }

    /// Whether `i` and `j` are neighbours.
    pub fn has_edge(&self, i: usize, j: usize) -> bool {
        self.neighbours[i].binary_search(&(j as u32)).is_ok()
    }

    /// The 0/1 adjacency matrix.
    pub fn adjacency(&self) -> Vec<Vec<u8>> {
        let n = self.len();
        let mut adjacency = vec![vec![0u8; n]; n];
        for (i, list) in self.neighbours.iter().enumerate() {
            for &j in list {
                adjacency[i][j as usize] = 1;
            }
        }
        adjacency
    }

    fn distances_from(&self, source: usize) -> Vec<Option<usize>> {
        let mut distance = vec![None; self.len()];
        let mut queue = VecDeque::new();
        distance[source] = Some(0);
        queue.push_back(source);
        while let Some(node) = queue.pop_front() {
            let next = distance[node].map_or(0, |d| d + 1);
            for &j in &self.neighbours[node] {
                let j = j as usize;
                if distance[j].is_none() {
                    distance[j] = Some(next);
                    queue.push_back(j);
                }
            }
        }
        distance
    }

    /// An error unless every agent can be reached from agent 0.
    pub fn check_connected(&self) -> Result<(), GraphError> {
        if self.is_empty() {
            return Ok(());
        }
        match self.distances_from(0).iter().position(Option::is_none) {
            Some(unreached) => Err(GraphError::Disconnected { unreached }),
            None => Ok(()),
        }
    }

    /// The longest shortest path; the graph must be connected. Breadth-first searches from
    /// every node, 64 at a time (one bit each) and the batches in parallel: a level then
    /// costs one pass over the edges for 64 searches, where one search at a time made the
    /// diameter most of the setup of a 10 000-agent run.
    pub fn diameter(&self) -> usize {
        use rayon::prelude::*;
        let sources = self.len().div_ceil(64);
        (0..sources)
            .into_par_iter()
            .map(|batch| self.widest_from(batch * 64..self.len().min(batch * 64 + 64)))
            .max()
            .unwrap_or(0)
    }

    /// The largest distance from any of `sources` (at most 64) to a node it reaches.
    fn widest_from(&self, sources: std::ops::Range<usize>) -> usize {
        let n = self.len();
        let (mut seen, mut frontier, mut next) = (vec![0u64; n], vec![0u64; n], vec![0u64; n]);
        for (bit, s) in sources.enumerate() {
            seen[s] |= 1 << bit;
            frontier[s] |= 1 << bit;
        }
        let mut depth = 0;
        loop {
            let mut reached_any = 0u64;
            for (v, list) in self.neighbours.iter().enumerate() {
                let reached = list.iter().fold(0u64, |acc, &u| acc | frontier[u as usize]) & !seen[v];
                next[v] = reached;
                seen[v] |= reached;
                reached_any |= reached;
            }
            if reached_any == 0 {
                return depth;
            }
            depth += 1;
            std::mem::swap(&mut frontier, &mut next);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn path(n: usize) -> Vec<Vec<u8>> {
        let mut a = vec![vec![0u8; n]; n];
        for i in 0..n - 1 {
            a[i][i + 1] = 1;
            a[i + 1][i] = 1;
        }
        a
    }

    /// The diameter by one breadth-first search per node, as defined.
    fn diameter_one_search_at_a_time(g: &Graph) -> usize {
        (0..g.len()).map(|s| g.distances_from(s).into_iter().flatten().max().unwrap_or(0)).max().unwrap_or(0)
    }

    #[test]
    fn diameter_in_batches_equals_one_search_at_a_time() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Sizes around the batch of 64, sparse and dense, and paths (the longest diameters).
        for n in [1, 2, 5, 63, 64, 65, 130, 300] {
            for p in [0.02, 0.1, 0.5] {
                // A random tree keeps the graph connected; the other edges come with p.
                let mut a = vec![vec![0u8; n]; n];
                for i in 1..n {
                    let j = rng.random_range(0..i);
                    a[i][j] = 1;
                    a[j][i] = 1;
                }
                for i in 0..n {
                    for j in i + 1..n {
                        if rng.random_bool(p) {
                            a[i][j] = 1;
                            a[j][i] = 1;
                        }
                    }
                }
                let g = Graph::from_adjacency(&a).expect("connected");
                assert_eq!(g.diameter(), diameter_one_search_at_a_time(&g), "n {n} p {p}");
            }
            let g = Graph::from_adjacency(&path(n)).expect("valid");
            assert_eq!(g.diameter(), n - 1, "path of {n}");
        }
    }

    #[test]
    fn path_graph_by_hand() {
        let g = Graph::from_adjacency(&path(5)).expect("valid");
        assert_eq!(g.diameter(), 4);
        assert_eq!(g.max_degree(), 2);
        assert_eq!(g.neighbours(2), &[1, 3]);
        assert_eq!(g.edge_count(), 4);
        assert_eq!(g.adjacency(), path(5));
    }

    #[test]
    fn bad_adjacency_names_the_index() {
        let mut a = path(4);
        a[0][2] = 1;
        assert_eq!(Graph::from_adjacency(&a), Err(GraphError::Asymmetric { i: 0, j: 2, value: 1, mirror: 0 }));
        let mut b = path(4);
        b[1][2] = 0;
        b[2][1] = 0;
        assert_eq!(Graph::from_adjacency(&b), Err(GraphError::Disconnected { unreached: 2 }));
        let mut c = path(3);
        c[1].pop();
        assert!(matches!(Graph::from_adjacency(&c), Err(GraphError::NotSquare { row: 1, .. })));
    }

    #[test]
    fn erdos_renyi_is_seeded_connected_and_symmetric() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let g = Graph::erdos_renyi_connected(20, 0.3, &mut rng).expect("connected");
        let mut again = ChaCha8Rng::seed_from_u64(7);
        assert_eq!(g, Graph::erdos_renyi_connected(20, 0.3, &mut again).expect("connected"));
        assert!(g.check_connected().is_ok());
        assert_eq!(Graph::from_adjacency(&g.adjacency()).expect("valid"), g);
    }

    #[test]
    fn hopeless_density_is_an_error_not_a_hang() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert!(matches!(Graph::erdos_renyi_connected(50, 0.0, &mut rng), Err(GraphError::NeverConnected { .. })));
    }
}
